//! The stage's cycle clock: an absolute timerfd (CLOCK_MONOTONIC, one shot re-armed every
//! tick) that can be steered: with distributed clocks the next tick moves by the phase lock's
//! correction, so the cycle follows the bus's reference clock instead of the host's.
//! Without corrections it ticks like `touchplan_runtime::PeriodicTimer`: tick `i` at
//! `start + i * period`, late reads report the ticks they skipped.

use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use touchplan_ipc::monotonic_ns;
use touchplan_runtime::Tick;

/// The steerable cycle timer.
#[derive(Debug)]
pub struct SteeredTimer {
    fd: OwnedFd,
    period_ns: u64,
    next_ns: u64,
    index: u64,
    /// Sum of the corrections applied (ns).
    pub steered_ns: i64,
}

fn timespec(ns: u64) -> libc::timespec {
    libc::timespec {
        tv_sec: (ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (ns % 1_000_000_000) as libc::c_long,
    }
}

impl SteeredTimer {
    /// A timer whose first tick (index 0) is one period from now.
    pub fn new(period_ns: u64) -> io::Result<Self> {
        // SAFETY: plain system call; the result is checked.
        let raw = unsafe {
            libc::timerfd_create(
                libc::CLOCK_MONOTONIC,
                libc::TFD_NONBLOCK | libc::TFD_CLOEXEC,
            )
        };
        if raw < 0 {
            return Err(io::Error::last_os_error());
        }
        // SAFETY: `raw` is a fresh descriptor we own.
        let fd = unsafe { OwnedFd::from_raw_fd(raw) };
        let t = Self {
            fd,
            period_ns: period_ns.max(1),
            next_ns: monotonic_ns() + period_ns,
            index: 0,
            steered_ns: 0,
        };
        t.arm()?;
        Ok(t)
    }

    fn arm(&self) -> io::Result<()> {
        let spec = libc::itimerspec {
            it_interval: timespec(0),
            it_value: timespec(self.next_ns.max(1)),
        };
        // SAFETY: valid fd and itimerspec.
        let rc = unsafe {
            libc::timerfd_settime(
                self.fd.as_raw_fd(),
                libc::TFD_TIMER_ABSTIME,
                &spec,
                std::ptr::null_mut(),
            )
        };
        if rc < 0 {
            return Err(io::Error::last_os_error());
        }
        Ok(())
    }

    /// The descriptor to wait on.
    pub fn fd(&self) -> RawFd {
        self.fd.as_raw_fd()
    }

    /// The scheduled time of the next tick (ns).
    pub fn next_ns(&self) -> u64 {
        self.next_ns
    }

    /// Reads the timer without blocking: the tick, if it expired. A late reader gets the
    /// latest tick due; `missed` counts the ones skipped.
    pub fn try_tick(&mut self) -> io::Result<Option<Tick>> {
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
            let e = io::Error::last_os_error();
            return match e.kind() {
                io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted => Ok(None),
                _ => Err(e),
            };
        }
        if count == 0 || woke_ns < self.next_ns {
            return Ok(None);
        }
        let mut missed = 0;
        while self.next_ns + self.period_ns <= woke_ns {
            self.next_ns += self.period_ns;
            self.index += 1;
            missed += 1;
        }
        let tick = Tick {
            index: self.index,
            scheduled_ns: self.next_ns,
            woke_ns,
            missed,
        };
        self.next_ns += self.period_ns;
        self.index += 1;
        self.arm()?;
        Ok(Some(tick))
    }

    /// Stops the timer (the lockstep clock takes over): it expires no more, and an expiry not
    /// read yet is consumed, so the descriptor is not readable again.
    pub fn disarm(&mut self) -> io::Result<()> {
        let spec = libc::itimerspec {
            it_interval: timespec(0),
            it_value: timespec(0),
        };
        // SAFETY: valid fd and itimerspec.
        let rc =
            unsafe { libc::timerfd_settime(self.fd.as_raw_fd(), 0, &spec, std::ptr::null_mut()) };
        if rc < 0 {
            return Err(io::Error::last_os_error());
        }
        let mut count: u64 = 0;
        // SAFETY: reading 8 bytes into a u64 from a non-blocking timerfd (EAGAIN when none).
        let _ = unsafe {
            libc::read(
                self.fd.as_raw_fd(),
                (&mut count as *mut u64).cast(),
                std::mem::size_of::<u64>(),
            )
        };
        Ok(())
    }

    /// Moves the next tick by `ns` (negative: earlier), never into the past.
    pub fn steer(&mut self, ns: i64) -> io::Result<()> {
        if ns == 0 {
            return Ok(());
        }
        let now = monotonic_ns();
        let next = self.next_ns.saturating_add_signed(ns).max(now + 1);
        self.steered_ns += next as i64 - self.next_ns as i64;
        self.next_ns = next;
        self.arm()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wait(t: &mut SteeredTimer) -> Tick {
        loop {
            if let Some(tick) = t.try_tick().expect("read") {
                return tick;
            }
            std::thread::sleep(std::time::Duration::from_micros(100));
        }
    }

    #[test]
    fn ticks_skips_and_steers() {
        let mut t = SteeredTimer::new(2_000_000).expect("timer");
        let a = wait(&mut t);
        assert_eq!((a.index, a.missed), (0, 0));
        let b = wait(&mut t);
        assert_eq!(b.index, a.index + 1 + b.missed);
        assert_eq!(
            b.scheduled_ns - a.scheduled_ns,
            (b.index - a.index) * 2_000_000
        );
        // a reader 3 periods late gets the latest due tick
        std::thread::sleep(std::time::Duration::from_millis(7));
        let c = wait(&mut t);
        assert!(c.missed >= 2, "{c:?}");
        assert_eq!(
            c.scheduled_ns - b.scheduled_ns,
            (c.index - b.index) * 2_000_000
        );
        // steering moves the next tick
        let before = t.next_ns();
        t.steer(-300_000).expect("steer");
        assert_eq!(t.next_ns(), before - 300_000);
        let d = wait(&mut t);
        assert_eq!(d.scheduled_ns, before - 300_000 + d.missed * 2_000_000);
        assert_eq!(
            d.scheduled_ns + d.missed * 2_000_000,
            before - 300_000 + d.missed * 2_000_000
        );
    }
}
