//! Round trip of one iceoryx2 hop beside a Unix-domain-socket baseline, same payload, same run.
//!
//! The initiator (this process) re-executes its own binary as `ping-responder` in the same
//! iceoryx2 configuration and namespace, and echoes messages with it over four transports, one
//! after the other, in this fixed order (both sides know it):
//!
//! 1. `iceoryx2_event`: publish on `<ns>/probe/ping`, notify `<ns>/probe/ping/event`; the
//!    responder sleeps in its listener, receives, publishes on `<ns>/probe/pong` and notifies
//!    `<ns>/probe/pong/event`, on which the initiator sleeps. The stages' way of waking up.
//!    The iceoryx2 listener's own wait (`Listener::timed_wait`).
//! 2. `iceoryx2_epoll`: the same, but each side sleeps in touchplan's epoll
//!    [`Waiter`](touchplan_runtime::Waiter) with the listener attached and drains it with
//!    `try_wait`: exactly how the stages wake up. (iceoryx2 0.10's `timed_wait` makes seven
//!    system calls per wake-up: fcntl x2, setsockopt, recvfrom, and after it fcntl x2, recvfrom;
//!    this path makes three: epoll_wait, recvfrom x2.)
//! 3. `iceoryx2_busy`: the same publish-subscribe services, both sides spinning on `receive`
//!    (no events, no system call): the lower bound of a shared-memory hop.
//! 4. `uds_stream`: a `socketpair(AF_UNIX, SOCK_STREAM)`, blocking `write`/`read`.
//! 5. `uds_dgram`: a `socketpair(AF_UNIX, SOCK_DGRAM)`, blocking `send`/`recv`.
//!
//! Every message carries a 24-byte header (sequence number, send time, length, flags) and
//! `payload` bytes. The iceoryx2 sample type is [`ProbePing<N>`] with the smallest capacity `N`
//! (a power of two, 64..=65536) that holds the payload; each side writes a whole sample per
//! message (`24 + N` bytes, at most twice the socket's), the sockets copy `24 + payload` bytes
//! through the kernel twice. Each transport runs `warmup` round trips, then `count` timed ones,
//! then a stop message that moves both sides to the next transport.

mod initiator;
mod ports;
mod responder;
mod sockets;
mod table;

pub use initiator::run;
pub use responder::respond;
pub use table::print_table;

use crate::stats::{Summary, summarize};
use anyhow::{Context, bail};
use serde::Serialize;
use std::io::{Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::os::unix::net::{UnixDatagram, UnixStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use touchplan_ipc::iceoryx2::port::listener::Listener;
use touchplan_ipc::iceoryx2::port::notifier::Notifier;
use touchplan_ipc::iceoryx2::port::publisher::Publisher as IoxPublisher;
use touchplan_ipc::iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use touchplan_ipc::iceoryx2::prelude::*;
use touchplan_ipc::{IoxNode, Namespace, Service, monotonic_ns};

/// One ping or pong message on iceoryx2, `N` payload bytes of capacity.
///
/// iceoryx2 type name: `touchplan.ProbePing.v1` (for every capacity; the capacity is part of
/// the type's size, which iceoryx2 checks too).
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("touchplan.ProbePing.v1")]
pub struct ProbePing<const N: usize> {
    /// Round-trip number (the pong echoes it).
    pub seq: u64,
    /// CLOCK_MONOTONIC when the ping was sent (ns).
    pub t_sent_ns: u64,
    /// Valid bytes in `data`.
    pub len: u32,
    /// [`STOP`]: the last message of a transport.
    pub flags: u32,
    /// Payload.
    pub data: [u8; N],
}

/// `flags` of the last message of a transport.
pub const STOP: u32 = 1;
/// Header bytes of every message (seq, t_sent_ns, len, flags).
pub const HEADER_BYTES: usize = 24;
/// Largest payload.
pub const MAX_PAYLOAD: usize = 65536;
/// File descriptor of the stream socket in the responder.
pub const STREAM_FD: RawFd = 3;
/// File descriptor of the datagram socket in the responder.
pub const DGRAM_FD: RawFd = 4;

/// The transports, in the order they run (the `name` keys of the JSON output).
pub const TRANSPORTS: [&str; 5] = [
    "iceoryx2_event",
    "iceoryx2_epoll",
    "iceoryx2_busy",
    "uds_stream",
    "uds_dgram",
];

/// How an iceoryx2 side waits for the next message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// `Listener::timed_wait`.
    Listener,
    /// touchplan's epoll `Waiter` + `Listener::try_wait`.
    Epoll,
    /// Spinning on `receive`.
    Busy,
}

const IOX_MODES: [(&str, Mode); 3] = [
    ("iceoryx2_event", Mode::Listener),
    ("iceoryx2_epoll", Mode::Epoll),
    ("iceoryx2_busy", Mode::Busy),
];

/// The iceoryx2 capacity used for `payload` bytes: the smallest power of two >= 64 that fits.
pub fn capacity_for(payload: usize) -> usize {
    payload.max(64).next_power_of_two()
}

static STOP_REQUESTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP_REQUESTED.store(true, Ordering::Relaxed);
}

/// Installs SIGINT/SIGTERM handlers that make both sides end their loops cleanly.
pub fn install_stop_handlers() {
    // SAFETY: the handler only stores to an atomic (async-signal-safe).
    unsafe {
        let mut sa: libc::sigaction = std::mem::zeroed();
        sa.sa_sigaction = on_signal as *const () as usize;
        libc::sigemptyset(&mut sa.sa_mask);
        libc::sigaction(libc::SIGINT, &sa, std::ptr::null_mut());
        libc::sigaction(libc::SIGTERM, &sa, std::ptr::null_mut());
    }
}

fn stop_requested() -> bool {
    STOP_REQUESTED.load(Ordering::Relaxed)
}

/// Options shared by both sides.
#[derive(Debug, Clone)]
pub struct PingOptions {
    /// Timed round trips per transport.
    pub count: usize,
    /// Untimed round trips first.
    pub warmup: usize,
    /// Payload bytes (after the 24-byte header).
    pub payload: usize,
    /// SCHED_FIFO priority of both sides.
    pub fifo: Option<u8>,
    /// CPU of the initiator and of the responder.
    pub cpus: Option<(usize, usize)>,
}

/// One transport's round trips.
#[derive(Debug, Clone, Serialize)]
pub struct TransportResult {
    /// Key, see [`TRANSPORTS`].
    pub name: String,
    /// Timed round trips.
    pub count: usize,
    /// Round-trip time percentiles (us).
    pub rtt_us: Summary,
    /// Why it did not run (then `count` is 0).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub skipped: Option<String>,
}

/// The ratios asked for (each at p50).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Ratios {
    /// iceoryx2_event / uds_stream.
    pub event_over_uds_p50: Option<f64>,
    /// iceoryx2_epoll / uds_stream.
    pub epoll_over_uds_p50: Option<f64>,
    /// iceoryx2_busy / uds_stream.
    pub busy_over_uds_p50: Option<f64>,
    /// iceoryx2_event / uds_dgram.
    pub event_over_uds_dgram_p50: Option<f64>,
}

/// Everything `touchplan-probe ping` reports.
#[derive(Debug, Clone, Serialize)]
pub struct PingReport {
    /// Payload bytes per message.
    pub payload_bytes: usize,
    /// Bytes per socket message (header + payload).
    pub socket_message_bytes: usize,
    /// Bytes of one iceoryx2 sample (header + capacity).
    pub iceoryx2_sample_bytes: usize,
    /// Timed round trips per transport.
    pub count: usize,
    /// Untimed round trips per transport first.
    pub warmup: usize,
    /// SCHED_FIFO priority of both sides.
    pub fifo_priority: Option<u8>,
    /// CPUs of initiator and responder.
    pub cpus: Option<[usize; 2]>,
    /// Per transport, in [`TRANSPORTS`] order.
    pub transports: Vec<TransportResult>,
    /// Ratios at p50.
    pub ratios: Ratios,
}

fn rt_apply(
    fifo: Option<u8>,
    cpu: Option<usize>,
) -> anyhow::Result<touchplan_runtime::rt::RtGuard> {
    let rt = touchplan_runtime::rt::RtSettings {
        fifo_priority: fifo,
        cpu_affinity: cpu.into_iter().collect(),
        mlockall: fifo.is_some(),
        cpu_dma_latency_us: None,
        spin_us: None,
    };
    rt.apply().context("applying --fifo/--cpu")
}
