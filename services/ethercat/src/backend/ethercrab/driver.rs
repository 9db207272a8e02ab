//! Our own TX/RX loop over ethercrab's `PduTx`/`PduRx`, instead of `ethercrab::std::tx_rx_task`,
//! which ends for good when a reply arrives after its timeout (ethercrab issue #293).
//!
//! [`Driver::poll`] runs an ethercrab future (bring-up: discovery, SDO, state transitions) on
//! the calling thread until it completes or a deadline passes: poll it, send every frame
//! ethercrab marked sendable, wait (ppoll, ns deadline) for replies and hand each to
//! `PduRx::receive_frame`. A reply ethercrab no longer waits for (late, or for a frame it
//! already gave up on) makes `receive_frame` fail: the frame is dropped and counted
//! ([`DriverStats::stray`]), nothing ends. The future survives a deadline (it is polled again at
//! the next call), so a bring-up advances a little in every cycle while heartbeats go on.
//!
//! The cyclic exchange does not use ethercrab's futures (see [`super::cyclic`]); frames of it
//! that arrive during a bring-up are recognised and counted as late.

use super::Wire;
use super::cyclic;
use core::future::Future;
use core::pin::Pin;
use core::task::{Context, Poll, Waker};
use ethercrab::{PduRx, PduTx};
use touchplan_ipc::monotonic_ns;

/// Counters of the driver.
#[derive(Debug, Clone, Copy, Default)]
pub struct DriverStats {
    /// Frames sent for ethercrab.
    pub sent: u64,
    /// Replies handed to ethercrab.
    pub received: u64,
    /// Replies ethercrab did not take (late or unsolicited): dropped.
    pub stray: u64,
    /// Cyclic frames that arrived while ethercrab had the bus: dropped.
    pub late_cyclic: u64,
    /// Send errors.
    pub send_errors: u64,
    /// Why ethercrab refused the last stray reply.
    pub last_stray: Option<ethercrab::error::Error>,
}

/// The TX/RX loop's state: ethercrab's frame ends and the socket.
pub struct Driver {
    tx: PduTx<'static>,
    rx: PduRx<'static>,
    /// The bus (shared with the cyclic exchange).
    pub wire: Box<dyn Wire>,
    buf: Box<[u8; 2048]>,
    /// Counters.
    pub stats: DriverStats,
}

fn dispatch(rx: &mut PduRx<'static>, stats: &mut DriverStats, frame: &[u8]) {
    if cyclic::is_cyclic(frame) {
        stats.late_cyclic += 1;
        return;
    }
    match rx.receive_frame(frame) {
        Ok(ethercrab::ReceiveAction::Processed) => stats.received += 1,
        Ok(_) => {}
        Err(e) => {
            stats.stray += 1;
            stats.last_stray = Some(e);
        }
    }
}

/// Longest wait between two polls of a pending future (its timers are checked when polled).
const REPOLL_NS: u64 = 200_000;

impl Driver {
    /// A driver over ethercrab's frame ends and the socket.
    pub fn new(tx: PduTx<'static>, rx: PduRx<'static>, wire: Box<dyn Wire>) -> Self {
        Self {
            tx,
            rx,
            wire,
            buf: Box::new([0; 2048]),
            stats: DriverStats::default(),
        }
    }

    fn send_pending(&mut self) {
        while let Some(frame) = self.tx.next_sendable_frame() {
            let wire = &self.wire;
            let r = frame.send_blocking(|bytes| {
                wire.send(bytes)
                    .map(|()| bytes.len())
                    .map_err(|_| ethercrab::error::Error::SendFrame)
            });
            match r {
                Ok(_) => self.stats.sent += 1,
                Err(_) => self.stats.send_errors += 1,
            }
        }
    }

    /// Hands one received frame to ethercrab (or counts it).
    pub fn dispatch(&mut self, frame: &[u8]) {
        dispatch(&mut self.rx, &mut self.stats, frame);
    }

    fn drain(&mut self) -> std::io::Result<()> {
        while let Some(n) = self.wire.try_recv(&mut self.buf[..])? {
            dispatch(&mut self.rx, &mut self.stats, &self.buf[..n]);
        }
        Ok(())
    }

    /// Polls `fut` until it is ready or CLOCK_MONOTONIC passes `deadline_ns`.
    pub fn poll<F: Future + ?Sized>(
        &mut self,
        mut fut: Pin<&mut F>,
        deadline_ns: u64,
    ) -> std::io::Result<Poll<F::Output>> {
        let mut cx = Context::from_waker(Waker::noop());
        loop {
            if let Poll::Ready(v) = fut.as_mut().poll(&mut cx) {
                return Ok(Poll::Ready(v));
            }
            self.send_pending();
            let now = monotonic_ns();
            if now >= deadline_ns {
                return Ok(Poll::Pending);
            }
            if self.wire.wait_readable(deadline_ns.min(now + REPOLL_NS))? {
                self.drain()?;
            }
        }
    }

    /// Drops whatever is queued on the socket (counted).
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.drain()
    }
}
