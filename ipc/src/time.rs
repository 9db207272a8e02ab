//! Time: CLOCK_MONOTONIC in nanoseconds, and the process's stage clock (real time or lockstep)
//! that every header is stamped with.
//!
//! In real time (the default, and what the robot runs) [`now_ns`] is [`monotonic_ns`]. In
//! lockstep ([`ClockMode::Lockstep`], set once at start-up from [`CLOCK_ENV`] by the stage
//! runtime) it is the *virtual* time of the cycle the process is working on: the ethercat stage,
//! the cycle master, sets tick k's time `LOCKSTEP_EPOCH_NS + k * period`, and every other stage
//! takes the time of the input that woke it ([`advance_to`]: the joint state's stamp, the process
//! data's, a CAN frame's). So a header's `t_produced_ns`, a staleness check or a filter's age are
//! the same numbers on any host, however busy (ROS 2's `use_sim_time`, with the clock carried by
//! the data). Waits, deadlines, heartbeats and the power relay's dead-man keep
//! [`monotonic_ns`]: they are about the host, not about the experiment.
//!
//! ```
//! use touchplan_ipc::time::{self, ClockMode};
//! // a process that is not told otherwise runs on the host's clock
//! assert_eq!(time::mode(), ClockMode::RealTime);
//! assert!(time::now_ns() > 0);
//! ```

use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};

/// The environment variable that puts a process's stage clock into lockstep
/// (`TOUCHPLAN_CLOCK=lockstep`; anything else, or unset, is real time). The supervisor sets it
/// for every stage of a launch whose `[clock] mode` is `"lockstep"`.
pub const CLOCK_ENV: &str = "TOUCHPLAN_CLOCK";

/// Virtual time of cycle 0 in lockstep (1 s: never 0, which means "none" in several fields).
pub const LOCKSTEP_EPOCH_NS: u64 = 1_000_000_000;

/// Which clock the process's stage clock follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClockMode {
    /// CLOCK_MONOTONIC of the host (the default).
    RealTime,
    /// The virtual time of the cycle being worked on ([`advance_to`]).
    Lockstep,
}

impl ClockMode {
    /// The mode [`CLOCK_ENV`] names (`"lockstep"`; anything else is real time).
    pub fn from_env() -> Self {
        match std::env::var(CLOCK_ENV).as_deref() {
            Ok("lockstep") => ClockMode::Lockstep,
            _ => ClockMode::RealTime,
        }
    }

    /// `"real-time"` or `"lockstep"`.
    pub fn as_str(self) -> &'static str {
        match self {
            ClockMode::RealTime => "real-time",
            ClockMode::Lockstep => "lockstep",
        }
    }
}

static MODE: AtomicU8 = AtomicU8::new(0);
static VIRTUAL_NS: AtomicU64 = AtomicU64::new(LOCKSTEP_EPOCH_NS);

/// Sets the process's clock mode (at start-up, before the first sample is sent).
pub fn set_mode(mode: ClockMode) {
    MODE.store(u8::from(mode == ClockMode::Lockstep), Ordering::Relaxed);
}

/// The process's clock mode.
pub fn mode() -> ClockMode {
    if MODE.load(Ordering::Relaxed) == 1 {
        ClockMode::Lockstep
    } else {
        ClockMode::RealTime
    }
}

/// Whether the process runs in lockstep.
pub fn is_lockstep() -> bool {
    mode() == ClockMode::Lockstep
}

/// The stage clock (ns): [`monotonic_ns`] in real time, the virtual time of the current cycle
/// in lockstep. What headers are stamped with ([`crate::Publisher::send`]) and what a stage's
/// step takes as "now".
pub fn now_ns() -> u64 {
    if is_lockstep() {
        VIRTUAL_NS.load(Ordering::Relaxed)
    } else {
        monotonic_ns()
    }
}

/// In lockstep: the virtual time is now `t_ns` (the time of the input being worked on; it never
/// goes back). In real time: nothing. Returns [`now_ns`] after the call.
pub fn advance_to(t_ns: u64) -> u64 {
    if is_lockstep() {
        VIRTUAL_NS.fetch_max(t_ns, Ordering::Relaxed).max(t_ns)
    } else {
        monotonic_ns()
    }
}

/// Nanoseconds of `CLOCK_MONOTONIC` (no allocation, vDSO call).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// `ns` nanoseconds as a `timespec` (for timerfd deadlines and periods).
pub fn timespec_of(ns: u64) -> libc::timespec {
    libc::timespec {
        tv_sec: (ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (ns % 1_000_000_000) as libc::c_long,
    }
}
