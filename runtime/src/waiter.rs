//! A zero-allocation event multiplexer (epoll) for the cyclic path.
//!
//! iceoryx2's `WaitSet` allocates a small `Vec` on every wake-up; the 1 kHz loop must allocate
//! nothing, so stages wait here instead. Anything with a file descriptor can be attached: an
//! iceoryx2 `Listener` (through [`FileDescriptorBased`]), a [`crate::PeriodicTimer`], a CAN
//! socket. Termination signals arrive through a `signalfd` (see [`crate::signals`]), so a
//! SIGTERM is seen at the next wait, whenever it arrived, and never kills a stage half-way.
//!
//! ## The optional spin before blocking
//!
//! A wake-up through the kernel costs what the machine's scheduling latency costs (here ~88 us
//! at p99 for an iceoryx2 event, against 1.9 us for a busy round trip). A stage pinned to a CPU
//! of its own may trade CPU time for it: with a spin of `S` us (`rt.spin_us` of the stage in the
//! launch file; the supervisor passes it as [`SPIN_ENV`], [`spin_from_env`]), every
//! [`Waiter::wait`] first polls its descriptors without blocking for up to `S` us (never past
//! the wait's deadline) and blocks only if nothing came. An event that arrives within the spin
//! is seen without a wake-up at all.
//!
//! The cost: up to `S` us of one CPU per wait, all of it when the event comes later than the
//! spin. A stage that waits once per 1 ms cycle for an event that comes `t` us after it starts
//! waiting spends `min(S, t)` us per cycle: the ethercat stage waiting for the simulator's
//! answer (`t` ~20-60 us) gets it at that cost; a stage that waits a whole period for its next
//! cycle spends the whole `S` every cycle (`S` = 100 us: 10 % of a CPU) for nothing. Off by
//! default; only for stages on isolated CPUs (a spinning SCHED_FIFO thread starves everything
//! below it on its CPU for the spin's length).

use iceoryx2::prelude::FileDescriptorBased;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use touchplan_ipc::time::{monotonic_ns, timespec_of};

/// The environment variable with a stage's spin before blocking, in microseconds (see the
/// module docs); unset or 0: no spin.
pub const SPIN_ENV: &str = "TOUCHPLAN_SPIN_US";

/// The longest spin a waiter takes from [`SPIN_ENV`] (one 1 kHz period).
pub const MAX_SPIN_US: u64 = 1_000;

/// The spin of [`SPIN_ENV`] in ns (0 when unset or not a number; at most [`MAX_SPIN_US`]), for
/// [`Waiter::set_spin_ns`]: the [`crate::Stage`] helper sets it on its waiter (once promoted,
/// for a standby), a stage's other waiters where they wait within a cycle.
pub fn spin_from_env() -> u64 {
    std::env::var(SPIN_ENV)
        .ok()
        .and_then(|v| v.trim().parse::<u64>().ok())
        .map_or(0, |us| us.min(MAX_SPIN_US) * 1_000)
}

/// At most this many attachments (bits of a [`Ready`] set).
pub const MAX_ATTACHMENTS: usize = 60;
const SIGNAL_TOKEN: u64 = 62;
const DEADLINE_TOKEN: u64 = 63;

/// Errors of the waiter.
#[derive(Debug, thiserror::Error)]
pub enum WaitError {
    /// More than [`MAX_ATTACHMENTS`] attachments.
    #[error("too many attachments (at most {MAX_ATTACHMENTS})")]
    TooManyAttachments,
    /// A system call failed.
    #[error("{call} failed: {source}")]
    Os {
        /// The failing call.
        call: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
}

fn os(call: &'static str) -> WaitError {
    WaitError::Os {
        call,
        source: std::io::Error::last_os_error(),
    }
}

/// Identifies an attachment in a [`Ready`] set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Token(u8);

/// The attachments that are readable.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Ready(u64);

impl Ready {
    /// Whether `token`'s attachment is readable.
    pub fn contains(&self, token: Token) -> bool {
        self.0 & (1 << token.0) != 0
    }
    /// Nothing readable.
    pub fn is_empty(&self) -> bool {
        self.0 == 0
    }
    pub(crate) fn remove(&mut self, token: Token) {
        self.0 &= !(1 << token.0);
    }
}

/// Why [`Waiter::wait`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// These attachments are readable (drain them: epoll is level-triggered).
    Ready(Ready),
    /// The deadline passed with nothing readable.
    Deadline,
    /// SIGTERM, SIGINT or SIGHUP was received: end cleanly.
    Terminate(i32),
}

/// An epoll set with a signalfd and a one-shot deadline timer built in.
#[derive(Debug)]
pub struct Waiter {
    epoll: OwnedFd,
    signals: Option<OwnedFd>,
    deadline: OwnedFd,
    next_token: u8,
    events: [libc::epoll_event; 64],
    spin_ns: u64,
    spins: SpinCounters,
}

/// What the spins of a waiter did (see the module docs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SpinCounters {
    /// Waits that found their event while spinning (no wake-up through the kernel).
    pub caught: u64,
    /// Waits whose spin ran out: they blocked after it.
    pub blocked: u64,
    /// Time spent spinning, ns.
    pub spun_ns: u64,
}

impl Waiter {
    /// A waiter that also reports termination signals (they must be blocked, see
    /// [`crate::signals::block_termination_signals`]).
    pub fn new() -> Result<Self, WaitError> {
        let mut w = Self::without_signals()?;
        let sfd = crate::signals::termination_signalfd().map_err(|source| WaitError::Os {
            call: "signalfd",
            source,
        })?;
        w.add(sfd.as_raw_fd(), SIGNAL_TOKEN)?;
        w.signals = Some(sfd);
        Ok(w)
    }

    /// A waiter that does not look at signals (for threads and tools that handle them elsewhere).
    pub fn without_signals() -> Result<Self, WaitError> {
        // SAFETY: plain syscalls, results checked.
        let ep = unsafe { libc::epoll_create1(libc::EPOLL_CLOEXEC) };
        if ep < 0 {
            return Err(os("epoll_create1"));
        }
        // SAFETY: fresh descriptor.
        let epoll = unsafe { OwnedFd::from_raw_fd(ep) };
        // SAFETY: plain syscall.
        let tfd = unsafe {
            libc::timerfd_create(
                libc::CLOCK_MONOTONIC,
                libc::TFD_NONBLOCK | libc::TFD_CLOEXEC,
            )
        };
        if tfd < 0 {
            return Err(os("timerfd_create"));
        }
        // SAFETY: fresh descriptor.
        let deadline = unsafe { OwnedFd::from_raw_fd(tfd) };
        let mut w = Self {
            epoll,
            signals: None,
            deadline,
            next_token: 0,
            events: [libc::epoll_event { events: 0, u64: 0 }; 64],
            spin_ns: 0,
            spins: SpinCounters::default(),
        };
        w.add(tfd, DEADLINE_TOKEN)?;
        Ok(w)
    }

    /// Spins up to `spin_ns` before blocking in every wait (see the module docs; 0, the
    /// default: never).
    pub fn set_spin_ns(&mut self, spin_ns: u64) {
        self.spin_ns = spin_ns;
    }

    /// The spin before blocking, ns (0: none).
    pub fn spin_ns(&self) -> u64 {
        self.spin_ns
    }

    /// What the spins did so far.
    pub fn spin_counters(&self) -> SpinCounters {
        self.spins
    }

    fn add(&mut self, fd: RawFd, token: u64) -> Result<(), WaitError> {
        let mut ev = libc::epoll_event {
            events: libc::EPOLLIN as u32,
            u64: token,
        };
        // SAFETY: valid epoll fd, valid event struct.
        let rc =
            unsafe { libc::epoll_ctl(self.epoll.as_raw_fd(), libc::EPOLL_CTL_ADD, fd, &mut ev) };
        if rc < 0 {
            return Err(os("epoll_ctl(ADD)"));
        }
        Ok(())
    }

    /// Attaches a raw file descriptor (it must stay open while attached).
    pub fn attach_fd(&mut self, fd: RawFd) -> Result<Token, WaitError> {
        if usize::from(self.next_token) >= MAX_ATTACHMENTS {
            return Err(WaitError::TooManyAttachments);
        }
        let token = Token(self.next_token);
        self.add(fd, u64::from(token.0))?;
        self.next_token += 1;
        Ok(token)
    }

    /// Attaches anything iceoryx2 can multiplex: a `Listener`, a [`crate::PeriodicTimer`].
    pub fn attach(&mut self, source: &impl FileDescriptorBased) -> Result<Token, WaitError> {
        // SAFETY: the descriptor is only registered with epoll, not stored or closed.
        let fd = unsafe { source.file_descriptor().native_handle() };
        self.attach_fd(fd)
    }

    fn arm_deadline(&self, at_ns: u64) -> Result<(), WaitError> {
        let spec = libc::itimerspec {
            it_interval: timespec_of(0),
            it_value: timespec_of(at_ns.max(1)),
        };
        // SAFETY: valid fd and spec.
        let rc = unsafe {
            libc::timerfd_settime(
                self.deadline.as_raw_fd(),
                libc::TFD_TIMER_ABSTIME,
                &spec,
                std::ptr::null_mut(),
            )
        };
        if rc < 0 {
            return Err(os("timerfd_settime(deadline)"));
        }
        Ok(())
    }

    fn disarm_deadline(&self) -> Result<(), WaitError> {
        let spec = libc::itimerspec {
            it_interval: timespec_of(0),
            it_value: timespec_of(0),
        };
        // SAFETY: valid fd and spec; a zero it_value disarms.
        let rc = unsafe {
            libc::timerfd_settime(self.deadline.as_raw_fd(), 0, &spec, std::ptr::null_mut())
        };
        if rc < 0 {
            return Err(os("timerfd_settime(disarm)"));
        }
        let mut buf = 0u64;
        // SAFETY: drain a possibly pending expiration (non-blocking fd).
        unsafe { libc::read(self.deadline.as_raw_fd(), (&mut buf as *mut u64).cast(), 8) };
        Ok(())
    }

    /// Waits until an attachment is readable, a termination signal arrives, or the absolute
    /// CLOCK_MONOTONIC time `deadline_ns` passes (`None`: no deadline). Allocates nothing.
    pub fn wait(&mut self, deadline_ns: Option<u64>) -> Result<Wake, WaitError> {
        match deadline_ns {
            Some(at) => {
                if at <= monotonic_ns() {
                    // Still report what is ready right now, with no wait.
                    return match self.poll(0)? {
                        Some(w) => Ok(w),
                        None => Ok(Wake::Deadline),
                    };
                }
                self.arm_deadline(at)?;
            }
            None => self.disarm_deadline()?,
        }
        if self.spin_ns > 0 {
            let start = monotonic_ns();
            let until = deadline_ns.map_or(start + self.spin_ns, |d| d.min(start + self.spin_ns));
            loop {
                if let Some(w) = self.poll(0)? {
                    self.spins.caught += 1;
                    self.spins.spun_ns += monotonic_ns().saturating_sub(start);
                    return Ok(w);
                }
                let now = monotonic_ns();
                if now >= until {
                    self.spins.blocked += 1;
                    self.spins.spun_ns += now.saturating_sub(start);
                    break;
                }
                std::hint::spin_loop();
            }
        }
        loop {
            if let Some(w) = self.poll(-1)? {
                return Ok(w);
            }
        }
    }

    fn poll(&mut self, timeout_ms: i32) -> Result<Option<Wake>, WaitError> {
        // SAFETY: the events buffer is valid for its length.
        let n = unsafe {
            libc::epoll_wait(
                self.epoll.as_raw_fd(),
                self.events.as_mut_ptr(),
                self.events.len() as i32,
                timeout_ms,
            )
        };
        if n < 0 {
            if std::io::Error::last_os_error().kind() == std::io::ErrorKind::Interrupted {
                return Ok(None);
            }
            return Err(os("epoll_wait"));
        }
        let mut ready = 0u64;
        let mut deadline = false;
        for ev in &self.events[..n as usize] {
            match ev.u64 {
                SIGNAL_TOKEN => {
                    if let Some(sig) = self.signals.as_ref().and_then(crate::signals::read_signal) {
                        return Ok(Some(Wake::Terminate(sig)));
                    }
                }
                DEADLINE_TOKEN => {
                    let mut buf = 0u64;
                    // SAFETY: non-blocking read of the expiration count.
                    unsafe {
                        libc::read(self.deadline.as_raw_fd(), (&mut buf as *mut u64).cast(), 8)
                    };
                    deadline = true;
                }
                t => ready |= 1 << t,
            }
        }
        if ready != 0 {
            Ok(Some(Wake::Ready(Ready(ready))))
        } else if deadline {
            Ok(Some(Wake::Deadline))
        } else {
            Ok(None)
        }
    }
}
