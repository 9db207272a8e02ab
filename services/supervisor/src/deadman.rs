//! The dead-man refresh of the power relay, on a thread of its own.
//!
//! The relay is energized only while it is refreshed every `power.refresh_ms`; a refresh later
//! than `power.timeout_ms` means it has already dropped, and power then stays off (no restart
//! after a power loss). The refresh therefore must never wait on the supervisor's housekeeping:
//! reaping, removing a dead instance's iceoryx2 resources, starting processes, answering control
//! requests and logging all happen on the watch thread, and they took 50-190 ms under load.
//!
//! [`DeadMan::start`] runs the refresh on its own thread, under the supervisor's `rt` when the
//! launch file sets one (SCHED_FIFO, CPU affinity, mlockall), with its own iceoryx2 node and
//! relay ports. The watch thread talks to it through atomics only:
//!
//! - [`DeadMan::set`]: whether power is wanted (a change wakes the thread at once through an
//!   eventfd: a cut goes out within microseconds, not at the next period);
//! - [`DeadMan::watch_alive`]: the watch thread's pass; a watch silent past
//!   `power.watch_timeout_ms` (hung, or starved) cuts power, so the thread never keeps a relay
//!   energized for a supervisor that no longer watches;
//! - [`DeadMan::lapse`]: a latched cut the thread decided (a late refresh, a stalled watch).
//!
//! What bounds its latency: per period it blocks only in `epoll_wait` on its timer and eventfd,
//! then reads three atomics and sends one sample (no lock shared with the watch, no allocation
//! after start, no logging). Its lateness is the machine's scheduling latency for the thread:
//! under SCHED_FIFO the figure `cyclictest` measures (p99 ~70 us here, multi-ms outliers); without
//! real-time priority, the normal scheduler's wake-up latency under the host's load.

use crate::launch::PowerSpec;
use crate::phase::{PhaseMark, WatchPhase};
use crate::power::{Refresh, Relay};
use anyhow::Context;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;
use touchplan_ipc::{IoxSettings, Namespace, monotonic_ns};
use touchplan_runtime::rt::RtSettings;
use touchplan_runtime::{PeriodicTimer, Waiter, Wake};

/// Why the dead-man cut power by itself (latched).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lapse {
    /// A refresh came later than the relay's timeout (the gap, ns): the relay had dropped.
    RefreshLate(u64),
    /// The watch thread was silent this long (ns), past `power.watch_timeout_ms`, in this step.
    WatchStalled(u64, WatchPhase),
}

impl std::fmt::Display for Lapse {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::RefreshLate(gap) => write!(
                f,
                "refresh lapsed ({:.0} ms after the previous one): relay dropped, stays off",
                *gap as f64 / 1e6
            ),
            Self::WatchStalled(gap, phase) => write!(
                f,
                "the supervisor's watch stalled for {:.0} ms ({phase}): power cut, stays off",
                *gap as f64 / 1e6
            ),
        }
    }
}

/// What the refresh thread measured.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DeadManStats {
    /// Refreshes sent.
    pub refreshes: u64,
    /// The largest gap between two consecutive energizing refreshes (ns).
    pub max_gap_ns: u64,
}

#[derive(Default)]
struct Shared {
    want: AtomicBool,
    stop: AtomicBool,
    watch_pass_ns: AtomicU64,
    lapse_gap_ns: AtomicU64,
    lapse_kind: AtomicU64, // 0 none, 1 refresh late, 2 watch stalled
    lapse_phase: std::sync::atomic::AtomicU8,
    phase: PhaseMark,
    refreshes: AtomicU64,
    max_gap_ns: AtomicU64,
    energized: AtomicBool,
}

/// The refresh thread's handle.
pub struct DeadMan {
    shared: Arc<Shared>,
    kick: Arc<OwnedFd>,
    thread: Option<JoinHandle<()>>,
}

fn eventfd() -> std::io::Result<OwnedFd> {
    // SAFETY: plain syscall; the result is checked.
    let fd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
    if fd < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: a fresh descriptor we own.
    Ok(unsafe { OwnedFd::from_raw_fd(fd) })
}

fn kick(fd: &OwnedFd) {
    let one: u64 = 1;
    // SAFETY: an 8-byte write to our eventfd; a full counter (EAGAIN) still wakes the reader.
    unsafe { libc::write(fd.as_raw_fd(), (&one as *const u64).cast(), 8) };
}

fn drain(fd: &OwnedFd) {
    let mut v: u64 = 0;
    // SAFETY: an 8-byte read from our non-blocking eventfd.
    unsafe { libc::read(fd.as_raw_fd(), (&mut v as *mut u64).cast(), 8) };
}

impl DeadMan {
    /// Starts the refresh thread: it opens the relay (`power/command`, and the GPIO line if
    /// configured) on a node of its own, applies `rt` to itself and sends a first cut. Returns
    /// once the relay is open (or with the error that prevented it).
    pub fn start(
        power: &PowerSpec,
        rt: &RtSettings,
        iox: &IoxSettings,
        ns: &Namespace,
    ) -> anyhow::Result<Self> {
        let shared = Arc::new(Shared::default());
        shared
            .watch_pass_ns
            .store(monotonic_ns(), Ordering::Relaxed);
        let kick_fd = Arc::new(eventfd().context("eventfd for the dead-man thread")?);
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), String>>();
        let (power, rt, iox, ns) = (power.clone(), rt.clone(), iox.clone(), ns.clone());
        let (sh, kfd) = (shared.clone(), kick_fd.clone());
        let thread = std::thread::Builder::new()
            .name("deadman".into())
            .spawn(move || {
                let setup = || -> anyhow::Result<_> {
                    let guard = rt.apply().context("applying the supervisor's rt")?;
                    let node = touchplan_runtime::create_node("supervisor-relay", &iox)?;
                    let relay = Relay::open(&power, &node, &ns)?;
                    let timer = PeriodicTimer::new(Duration::from_millis(power.refresh_ms))?;
                    let mut waiter = Waiter::without_signals()?;
                    waiter.attach(&timer)?;
                    waiter.attach_fd(kfd.as_raw_fd())?;
                    Ok((guard, node, relay, timer, waiter))
                };
                match setup() {
                    Ok((_guard, _node, mut relay, timer, mut waiter)) => {
                        relay.refresh(false);
                        let _ = ready_tx.send(Ok(()));
                        run(&sh, &kfd, &power, &mut relay, &timer, &mut waiter);
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(format!("{e:#}")));
                    }
                }
            })
            .context("starting the dead-man thread")?;
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Self {
                shared,
                kick: kick_fd,
                thread: Some(thread),
            }),
            Ok(Err(e)) => {
                let _ = thread.join();
                anyhow::bail!("{e}")
            }
            Err(_) => {
                let _ = thread.join();
                anyhow::bail!("the dead-man thread ended during its start")
            }
        }
    }

    /// Whether power is wanted; a change is sent at once.
    pub fn set(&self, energize: bool) {
        if self.shared.want.swap(energize, Ordering::AcqRel) != energize {
            kick(&self.kick);
        }
    }

    /// The watch thread's pass: call it every time round the watch loop.
    pub fn watch_alive(&self) {
        self.shared
            .watch_pass_ns
            .store(monotonic_ns(), Ordering::Release);
    }

    /// The watch thread's step marker: a stall is reported with the step it happened in.
    pub fn phase_mark(&self) -> PhaseMark {
        self.shared.phase.clone()
    }

    /// A cut the refresh thread latched by itself, if any.
    pub fn lapse(&self) -> Option<Lapse> {
        let gap = self.shared.lapse_gap_ns.load(Ordering::Acquire);
        match self.shared.lapse_kind.load(Ordering::Acquire) {
            1 => Some(Lapse::RefreshLate(gap)),
            2 => Some(Lapse::WatchStalled(
                gap,
                WatchPhase::from_u8(self.shared.lapse_phase.load(Ordering::Acquire)),
            )),
            _ => None,
        }
    }

    /// Clears a latched lapse (the operator's `touchplan power on`); the next refresh energizes
    /// again if power is wanted.
    pub fn clear_lapse(&self) {
        self.shared.lapse_kind.store(0, Ordering::Release);
        self.shared.lapse_gap_ns.store(0, Ordering::Release);
        kick(&self.kick);
    }

    /// Whether the last refresh sent energized the relay.
    pub fn energized(&self) -> bool {
        self.shared.energized.load(Ordering::Acquire)
    }

    /// Refreshes sent and the largest gap between two energizing ones.
    pub fn stats(&self) -> DeadManStats {
        DeadManStats {
            refreshes: self.shared.refreshes.load(Ordering::Relaxed),
            max_gap_ns: self.shared.max_gap_ns.load(Ordering::Relaxed),
        }
    }

    /// Cuts power and ends the thread (also on drop).
    pub fn stop(&mut self) {
        self.shared.want.store(false, Ordering::Release);
        self.shared.stop.store(true, Ordering::Release);
        kick(&self.kick);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for DeadMan {
    fn drop(&mut self) {
        self.stop();
    }
}

fn latch(sh: &Shared, kind: u64, gap: u64) {
    if sh.lapse_kind.load(Ordering::Acquire) == 0 {
        sh.lapse_gap_ns.store(gap, Ordering::Release);
        sh.lapse_kind.store(kind, Ordering::Release);
    }
}

fn run(
    sh: &Shared,
    kick_fd: &OwnedFd,
    power: &PowerSpec,
    relay: &mut Relay,
    timer: &PeriodicTimer,
    waiter: &mut Waiter,
) {
    let watch_timeout_ns = power.watch_timeout_ms * 1_000_000;
    let mut last_on_ns: Option<u64> = None;
    loop {
        // A failing wait must not keep the relay energized: cut and retry.
        let woke = waiter.wait(None);
        let _ = timer.try_tick();
        drain(kick_fd);
        if sh.stop.load(Ordering::Acquire) {
            relay.refresh(false);
            sh.energized.store(false, Ordering::Release);
            return;
        }
        let now = monotonic_ns();
        let watch_gap = now.saturating_sub(sh.watch_pass_ns.load(Ordering::Acquire));
        let mut want =
            sh.want.load(Ordering::Acquire) && sh.lapse_kind.load(Ordering::Acquire) == 0;
        if want && watch_gap > watch_timeout_ns {
            sh.lapse_phase
                .store(sh.phase.current() as u8, Ordering::Release);
            latch(sh, 2, watch_gap);
            want = false;
        }
        if woke.is_err() || matches!(woke, Ok(Wake::Terminate(_))) {
            want = false;
        }
        let done = relay.refresh(want);
        sh.refreshes.fetch_add(1, Ordering::Relaxed);
        if let Refresh::Lapsed(gap) = done {
            latch(sh, 1, gap);
            // The gap that lapsed is the largest one (the stats must show it).
            sh.max_gap_ns.fetch_max(gap, Ordering::Relaxed);
            want = false;
        }
        if want {
            if let Some(prev) = last_on_ns {
                sh.max_gap_ns
                    .fetch_max(now.saturating_sub(prev), Ordering::Relaxed);
            }
            last_on_ns = Some(now);
        } else {
            last_on_ns = None;
        }
        sh.energized.store(want, Ordering::Release);
    }
}
