//! The 1 kHz clock: an absolute-time periodic timer on a `timerfd`.
//!
//! The kernel keeps the schedule (`TFD_TIMER_ABSTIME`, a fixed first expiry plus a fixed
//! interval), so the ticks never drift, however late a wake-up is. A late reader sees more than
//! one expiration: those are counted as overruns and the tick index skips accordingly, so tick
//! `k` is always scheduled at `start + k * period`.
//!
//! The timer is a file descriptor: it plugs into the stage's [`crate::Waiter`] and, through
//! [`FileDescriptorBased`] and [`SynchronousMultiplexing`], into an iceoryx2 `WaitSet`.
//! (iceoryx2's own `attach_interval` rounds to whole milliseconds from "now" and loses ticks:
//! it is not a clock.)
//!
//! ```no_run
//! use std::time::Duration;
//! use touchplan_runtime::PeriodicTimer;
//! let timer = PeriodicTimer::new(Duration::from_millis(1)).unwrap();
//! for _ in 0..10 {
//!     let tick = timer.wait().unwrap();
//!     println!("tick {} scheduled at {} ns, {} missed", tick.index, tick.scheduled_ns, tick.missed);
//! }
//! ```

use iceoryx2::prelude::{FileDescriptor, FileDescriptorBased, SynchronousMultiplexing};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::time::Duration;
use touchplan_ipc::time::{monotonic_ns, timespec_of};

/// Errors of the clock.
#[derive(Debug, thiserror::Error)]
pub enum ClockError {
    /// The period is zero or too long.
    #[error("invalid timer period {0:?}: must be between 1 us and 1 h")]
    InvalidPeriod(Duration),
    /// A system call failed.
    #[error("{call} failed: {source}")]
    Os {
        /// The failing call.
        call: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
}

fn os(call: &'static str) -> ClockError {
    ClockError::Os {
        call,
        source: std::io::Error::last_os_error(),
    }
}

/// One tick of a [`PeriodicTimer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Index of this tick since the start (0, 1, 2, ...; skips over missed ticks).
    pub index: u64,
    /// The absolute CLOCK_MONOTONIC time this tick was scheduled for (ns).
    pub scheduled_ns: u64,
    /// When the reader woke up and read the timer (ns).
    pub woke_ns: u64,
    /// Ticks that expired unread before this one (overruns).
    pub missed: u64,
}

impl Tick {
    /// Wake-up delay: how late the reader woke after the scheduled time (ns).
    pub fn latency_ns(&self) -> u64 {
        self.woke_ns.saturating_sub(self.scheduled_ns)
    }
}

/// An absolute-time periodic timer (`timerfd`, CLOCK_MONOTONIC, `TFD_TIMER_ABSTIME`).
#[derive(Debug)]
pub struct PeriodicTimer {
    fd: OwnedFd,
    // A non-owning view of `fd` for iceoryx2's WaitSet.
    iox_fd: FileDescriptor,
    period_ns: u64,
    start_ns: u64,
    expirations: std::cell::Cell<u64>,
    overruns: std::cell::Cell<u64>,
}

impl PeriodicTimer {
    /// A timer whose first tick is one period from now.
    pub fn new(period: Duration) -> Result<Self, ClockError> {
        let period_ns = Self::check(period)?;
        Self::start_at(period, monotonic_ns() + period_ns)
    }

    /// A timer whose first tick (index 0) is at the absolute time `first_tick_ns`.
    pub fn start_at(period: Duration, first_tick_ns: u64) -> Result<Self, ClockError> {
        let period_ns = Self::check(period)?;
        // SAFETY: plain syscall; the result is checked.
        let raw = unsafe {
            libc::timerfd_create(
                libc::CLOCK_MONOTONIC,
                libc::TFD_NONBLOCK | libc::TFD_CLOEXEC,
            )
        };
        if raw < 0 {
            return Err(os("timerfd_create"));
        }
        // SAFETY: `raw` is a fresh descriptor we own.
        let fd = unsafe { OwnedFd::from_raw_fd(raw) };
        let spec = libc::itimerspec {
            it_interval: timespec_of(period_ns),
            it_value: timespec_of(first_tick_ns.max(1)),
        };
        // SAFETY: valid fd and itimerspec.
        let rc = unsafe {
            libc::timerfd_settime(raw, libc::TFD_TIMER_ABSTIME, &spec, std::ptr::null_mut())
        };
        if rc < 0 {
            return Err(os("timerfd_settime"));
        }
        // SAFETY: `fd` outlives `iox_fd` (both are fields of Self; iox_fd does not close it).
        let iox_fd = unsafe { FileDescriptor::non_owning_new_unchecked(raw) };
        Ok(Self {
            fd,
            iox_fd,
            period_ns,
            start_ns: first_tick_ns,
            expirations: std::cell::Cell::new(0),
            overruns: std::cell::Cell::new(0),
        })
    }

    fn check(period: Duration) -> Result<u64, ClockError> {
        let ns = period.as_nanos();
        if !(1_000..=3_600_000_000_000).contains(&ns) {
            return Err(ClockError::InvalidPeriod(period));
        }
        Ok(ns as u64)
    }

    /// The period in nanoseconds.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// The absolute time of tick 0 (ns).
    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }

    /// Ticks that expired unread since the start (a reader that woke too late).
    pub fn overruns(&self) -> u64 {
        self.overruns.get()
    }

    /// Absolute time of tick `index` (ns).
    pub fn scheduled_ns(&self, index: u64) -> u64 {
        self.start_ns + index * self.period_ns
    }

    /// Reads the timer without blocking: `Some(tick)` if at least one tick expired since the last
    /// read. Call it when a waiter reports the timer readable.
    pub fn try_tick(&self) -> Result<Option<Tick>, ClockError> {
        let mut count: u64 = 0;
        // SAFETY: reading 8 bytes into a u64 from a timerfd.
        let n = unsafe {
            libc::read(
                self.fd.as_raw_fd(),
                (&mut count as *mut u64).cast(),
                std::mem::size_of::<u64>(),
            )
        };
        let woke_ns = monotonic_ns();
        if n < 0 {
            let err = std::io::Error::last_os_error();
            return match err.kind() {
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::Interrupted => Ok(None),
                _ => Err(ClockError::Os {
                    call: "read(timerfd)",
                    source: err,
                }),
            };
        }
        if count == 0 {
            return Ok(None);
        }
        let expirations = self.expirations.get() + count;
        self.expirations.set(expirations);
        self.overruns.set(self.overruns.get() + count - 1);
        let index = expirations - 1;
        Ok(Some(Tick {
            index,
            scheduled_ns: self.scheduled_ns(index),
            woke_ns,
            missed: count - 1,
        }))
    }

    /// Blocks until the next tick.
    pub fn wait(&self) -> Result<Tick, ClockError> {
        loop {
            if let Some(t) = self.try_tick()? {
                return Ok(t);
            }
            let mut pfd = libc::pollfd {
                fd: self.fd.as_raw_fd(),
                events: libc::POLLIN,
                revents: 0,
            };
            // SAFETY: one valid pollfd.
            let rc = unsafe { libc::poll(&mut pfd, 1, -1) };
            if rc < 0 && std::io::Error::last_os_error().kind() != std::io::ErrorKind::Interrupted {
                return Err(os("poll(timerfd)"));
            }
        }
    }
}

impl AsRawFd for PeriodicTimer {
    fn as_raw_fd(&self) -> RawFd {
        self.fd.as_raw_fd()
    }
}

impl FileDescriptorBased for PeriodicTimer {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.iox_fd
    }
}

impl SynchronousMultiplexing for PeriodicTimer {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_scheduled_on_an_absolute_grid() {
        let t = PeriodicTimer::new(Duration::from_millis(1)).expect("timer");
        let mut last = None;
        for _ in 0..20 {
            let tick = t.wait().expect("tick");
            assert_eq!(tick.scheduled_ns, t.start_ns() + tick.index * 1_000_000);
            assert!(tick.woke_ns >= tick.scheduled_ns);
            if let Some(prev) = last {
                assert_eq!(tick.index, prev + 1 + tick.missed);
            }
            last = Some(tick.index);
        }
    }

    #[test]
    fn a_late_reader_counts_overruns_and_does_not_drift() {
        let t = PeriodicTimer::new(Duration::from_millis(1)).expect("timer");
        t.wait().expect("first");
        let before = t.overruns();
        std::thread::sleep(Duration::from_millis(5));
        let tick = t.wait().expect("late");
        assert!(tick.missed >= 3, "missed {}", tick.missed);
        assert_eq!(t.overruns() - before, tick.missed);
        assert_eq!(tick.scheduled_ns, t.start_ns() + tick.index * 1_000_000);
    }

    #[test]
    fn rejects_a_zero_period() {
        assert!(matches!(
            PeriodicTimer::new(Duration::ZERO),
            Err(ClockError::InvalidPeriod(_))
        ));
    }

    #[test]
    fn attaches_to_an_iceoryx2_waitset() {
        use iceoryx2::prelude::*;
        let ws = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .expect("waitset");
        let timer = PeriodicTimer::new(Duration::from_millis(1)).expect("timer");
        let guard = ws.attach_notification(&timer).expect("attach");
        let mut ticks = 0;
        while ticks < 5 {
            ws.wait_and_process_once(|a| {
                if a.has_event_from(&guard) && matches!(timer.try_tick(), Ok(Some(_))) {
                    ticks += 1;
                }
                CallbackProgression::Continue
            })
            .expect("wait");
        }
        assert_eq!(ticks, 5);
    }
}
