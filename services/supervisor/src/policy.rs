//! Restart decisions, without processes: policy, intensity (at most N restarts in T seconds)
//! and exponential backoff.

use crate::launch::{RestartPolicy, StageSpec};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// How a stage instance ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// Exit status 0.
    Clean,
    /// Non-zero exit, a signal, a silent heartbeat, a reported Fault.
    Failure,
}

/// What to do after a stage ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Start it again after this delay.
    Restart(Duration),
    /// Leave it stopped (its policy says so).
    Leave,
    /// The restart intensity is exceeded: give up on the stage (and cut power).
    GiveUp,
}

/// The restart history of one stage.
#[derive(Debug, Clone)]
pub struct RestartTracker {
    policy: RestartPolicy,
    max: u32,
    window: Duration,
    backoff: Duration,
    recent: VecDeque<Instant>,
    total: u32,
}

impl RestartTracker {
    /// From a stage's launch settings.
    pub fn new(spec: &StageSpec) -> Self {
        Self {
            policy: spec.restart,
            max: spec.max_restarts,
            window: Duration::from_secs_f64(spec.restart_window_s),
            backoff: Duration::from_millis(spec.backoff_ms),
            recent: VecDeque::new(),
            total: 0,
        }
    }

    /// Restarts so far.
    pub fn total(&self) -> u32 {
        self.total
    }

    /// Decides what follows an ending at `now`, and records a restart if there is one.
    pub fn on_end(&mut self, ending: Ending, now: Instant) -> Decision {
        let wanted = match self.policy {
            RestartPolicy::Permanent => true,
            RestartPolicy::Transient => ending == Ending::Failure,
            RestartPolicy::Temporary => false,
        };
        if !wanted {
            return Decision::Leave;
        }
        while self
            .recent
            .front()
            .is_some_and(|t| now.duration_since(*t) > self.window)
        {
            self.recent.pop_front();
        }
        if self.recent.len() as u32 >= self.max {
            return Decision::GiveUp;
        }
        // The first restart in a window is immediate (a single crash costs no extra time); each
        // further one waits backoff, 2 backoff, 4 backoff, ... (at most 1 s).
        let n = self.recent.len() as u32;
        let delay = if n == 0 {
            Duration::ZERO
        } else {
            self.backoff * 2u32.saturating_pow(n - 1).min(64)
        };
        self.recent.push_back(now);
        self.total += 1;
        Decision::Restart(delay.min(Duration::from_secs(1)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::launch::Launch;
    use std::path::Path;

    fn spec(extra: &str) -> StageSpec {
        let text = format!("[[stage]]\nname = \"a\"\ncommand = \"x\"\n{extra}\n");
        Launch::parse(&text, Path::new("t.toml"))
            .expect("launch")
            .stages[0]
            .clone()
    }

    #[test]
    fn at_most_n_restarts_in_the_window_with_doubling_backoff() {
        let mut t = RestartTracker::new(&spec(
            "max_restarts = 3\nrestart_window_s = 10.0\nbackoff_ms = 10",
        ));
        let t0 = Instant::now();
        let r = |ms| Decision::Restart(Duration::from_millis(ms));
        assert_eq!(t.on_end(Ending::Failure, t0), r(0));
        assert_eq!(t.on_end(Ending::Failure, t0), r(10));
        assert_eq!(t.on_end(Ending::Failure, t0), r(20));
        assert_eq!(t.on_end(Ending::Failure, t0), Decision::GiveUp);
        // Outside the window the history is forgotten.
        let later = t0 + Duration::from_secs(11);
        assert_eq!(t.on_end(Ending::Failure, later), r(0));
        assert_eq!(t.total(), 4);
    }

    #[test]
    fn policies() {
        let now = Instant::now();
        let mut transient = RestartTracker::new(&spec("restart = \"transient\""));
        assert_eq!(transient.on_end(Ending::Clean, now), Decision::Leave);
        assert!(matches!(
            transient.on_end(Ending::Failure, now),
            Decision::Restart(_)
        ));
        let mut temporary = RestartTracker::new(&spec("restart = \"temporary\""));
        assert_eq!(temporary.on_end(Ending::Failure, now), Decision::Leave);
        let mut permanent = RestartTracker::new(&spec(""));
        assert!(matches!(
            permanent.on_end(Ending::Clean, now),
            Decision::Restart(_)
        ));
    }
}
