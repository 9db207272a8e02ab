//! What the watch thread is doing right now, readable from the dead-man thread.
//!
//! The dead-man cuts power when the watch thread stays silent past `power.watch_timeout_ms`;
//! without more, the cut can only say "the watch stalled". The watch therefore marks each step
//! of its pass (waiting, reaping, removing a dead instance's iceoryx2 resources, spawning, ...)
//! in a [`PhaseMark`], an atomic shared with the dead-man thread: a stall is reported with the
//! step it happened in, and a slow step (one that took longer than [`SLOW_PHASE`]) is kept so
//! the watch can say so in words once per episode, even when it did not cost power.
//!
//! ```
//! use touchplan_supervisor::phase::{PhaseMark, WatchPhase};
//! let mark = PhaseMark::default();
//! mark.enter(WatchPhase::Reaping);
//! assert_eq!(mark.current(), WatchPhase::Reaping);
//! assert!(mark.take_slow().is_none()); // nothing took long yet
//! ```

use std::sync::Arc;
use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};
use std::time::Duration;
use touchplan_ipc::monotonic_ns;

/// A step of the watch thread's pass that took longer than this is reported.
pub const SLOW_PHASE: Duration = Duration::from_millis(100);

/// A step of the watch thread's pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum WatchPhase {
    /// Blocked in its wait (SIGCHLD, the 10 ms tick, a due restart): the normal state.
    Waiting = 0,
    /// Starting the next stage of the launch file.
    Starting,
    /// Reading the planner's active goal and republishing it.
    ReadingGoal,
    /// Reaping exited instances.
    Reaping,
    /// Taking heartbeats.
    Heartbeats,
    /// Timeouts, due restarts, standbys.
    Checking,
    /// Removing a dead instance's iceoryx2 resources (`Node::try_cleanup_dead_nodes`).
    RemovingDeadNodes,
    /// Spawning a stage process (fork and exec).
    Spawning,
    /// Killing an instance and waiting for its exit.
    Killing,
    /// Promoting a standby (signalling it).
    Promoting,
    /// Answering control requests.
    Control,
}

impl WatchPhase {
    const ALL: [WatchPhase; 11] = [
        Self::Waiting,
        Self::Starting,
        Self::ReadingGoal,
        Self::Reaping,
        Self::Heartbeats,
        Self::Checking,
        Self::RemovingDeadNodes,
        Self::Spawning,
        Self::Killing,
        Self::Promoting,
        Self::Control,
    ];

    /// The step in words, for log lines and the power cut's reason.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Waiting => "waiting for an event",
            Self::Starting => "starting a stage",
            Self::ReadingGoal => "reading the planner's active goal",
            Self::Reaping => "reaping exited instances",
            Self::Heartbeats => "taking heartbeats",
            Self::Checking => "checking timeouts and restarts",
            Self::RemovingDeadNodes => "removing a dead instance's iceoryx2 resources",
            Self::Spawning => "spawning a stage process",
            Self::Killing => "killing an instance and waiting for its exit",
            Self::Promoting => "promoting a standby",
            Self::Control => "answering control requests",
        }
    }

    pub(crate) fn from_u8(v: u8) -> Self {
        Self::ALL
            .get(usize::from(v))
            .copied()
            .unwrap_or(Self::Waiting)
    }
}

impl std::fmt::Display for WatchPhase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

#[derive(Default)]
struct Inner {
    phase: AtomicU8,
    since_ns: AtomicU64,
    slow_phase: AtomicU8,
    slow_ns: AtomicU64,
}

/// The watch thread's current step, shared with the dead-man thread (cheap to clone).
#[derive(Clone, Default)]
pub struct PhaseMark(Arc<Inner>);

impl PhaseMark {
    /// Marks the start of `phase`; the step before it is kept if it was slow.
    pub fn enter(&self, phase: WatchPhase) {
        let now = monotonic_ns();
        let since = self.0.since_ns.swap(now, Ordering::AcqRel);
        let prev = self.0.phase.swap(phase as u8, Ordering::AcqRel);
        let took = now.saturating_sub(since);
        // Waiting long is the normal state, not a slow step.
        if since != 0
            && prev != WatchPhase::Waiting as u8
            && took > SLOW_PHASE.as_nanos() as u64
            && took > self.0.slow_ns.load(Ordering::Acquire)
        {
            self.0.slow_phase.store(prev, Ordering::Release);
            self.0.slow_ns.store(took, Ordering::Release);
        }
    }

    /// The step the watch is in now.
    pub fn current(&self) -> WatchPhase {
        WatchPhase::from_u8(self.0.phase.load(Ordering::Acquire))
    }

    /// The step the watch is in and how long it has been in it.
    pub fn current_for(&self) -> (WatchPhase, Duration) {
        let since = self.0.since_ns.load(Ordering::Acquire);
        let d = if since == 0 {
            0
        } else {
            monotonic_ns().saturating_sub(since)
        };
        (self.current(), Duration::from_nanos(d))
    }

    /// The slowest step since the last call (longer than [`SLOW_PHASE`]), if any; clears it.
    pub fn take_slow(&self) -> Option<(WatchPhase, Duration)> {
        let ns = self.0.slow_ns.swap(0, Ordering::AcqRel);
        (ns > 0).then(|| {
            (
                WatchPhase::from_u8(self.0.slow_phase.load(Ordering::Acquire)),
                Duration::from_nanos(ns),
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_slow_step_is_kept_and_named_but_a_long_wait_is_not() {
        let m = PhaseMark::default();
        m.enter(WatchPhase::Waiting);
        std::thread::sleep(SLOW_PHASE + Duration::from_millis(20));
        m.enter(WatchPhase::Reaping);
        assert!(m.take_slow().is_none(), "a long wait is normal");
        m.enter(WatchPhase::RemovingDeadNodes);
        std::thread::sleep(SLOW_PHASE + Duration::from_millis(20));
        m.enter(WatchPhase::Waiting);
        let (p, d) = m.take_slow().expect("the slow step");
        assert_eq!(p, WatchPhase::RemovingDeadNodes);
        assert!(d > SLOW_PHASE, "{d:?}");
        assert!(m.take_slow().is_none(), "taken once");
    }

    #[test]
    fn every_phase_round_trips_through_its_number() {
        for p in WatchPhase::ALL {
            assert_eq!(WatchPhase::from_u8(p as u8), p);
            assert!(!p.as_str().is_empty());
        }
    }
}
