//! Saying what happens once per episode, in words: a stage on a busy host must not flood its log
//! with a line per state change (`running -> degraded -> running` 40 times a second) or per
//! missed deadline, and it must say why.
//!
//! [`StateLog`] reports a stage's state changes: each change is logged while they are rare; when
//! they come faster than [`StateLog::MAX_PER_SECOND`] the episode is announced once ("state
//! flapping between running and degraded: joint commands late") and summarised when it ends
//! (no change for [`EPISODE_END`]). [`MissLog`] does the same for deadline misses: "this host
//! cannot keep up: 37 deadline misses in the last second (late: the planner)", then "caught up
//! after 4.2 s: 120 misses". Both allocate nothing until they log (rarely), so they can sit on a
//! cyclic path.
//!
//! ```
//! use touchplan_runtime::StageState;
//! use touchplan_runtime::episodes::StateLog;
//! let mut log = StateLog::new();
//! let t = 1_000_000_000;
//! log.change(StageState::Running, StageState::Degraded, "joint commands late", t);
//! ```

use touchplan_ipc::StageState;

/// A quiet time this long ends an episode (ns).
pub const EPISODE_END: u64 = 2_000_000_000;
const SECOND: u64 = 1_000_000_000;

/// State changes, logged in words and rate-limited (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct StateLog {
    window_start: u64,
    in_window: u32,
    flapping: Option<Flap>,
    last_change: u64,
}

#[derive(Debug, Clone, Copy)]
struct Flap {
    since: u64,
    changes: u64,
    between: (StageState, StageState),
    why: &'static str,
}

impl StateLog {
    /// More changes than this in one second make an episode.
    pub const MAX_PER_SECOND: u32 = 4;

    /// Nothing logged yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// A change `from -> to` at `now_ns` for `why` (a phrase: "joint commands late").
    pub fn change(&mut self, from: StageState, to: StageState, why: &'static str, now_ns: u64) {
        self.end_if_quiet(now_ns);
        self.last_change = now_ns;
        if now_ns.saturating_sub(self.window_start) > SECOND {
            self.window_start = now_ns;
            self.in_window = 0;
        }
        self.in_window += 1;
        match &mut self.flapping {
            Some(f) => {
                f.changes += 1;
                if f.why.is_empty() {
                    f.why = why;
                }
            }
            None if self.in_window > Self::MAX_PER_SECOND => {
                tracing::warn!(
                    "state flapping between {from} and {to} ({} changes within 1 s){}{why}; \
                     further changes are summarised when it settles",
                    self.in_window,
                    if why.is_empty() { "" } else { ": " }
                );
                self.flapping = Some(Flap {
                    since: now_ns,
                    changes: 0,
                    between: (from, to),
                    why,
                });
            }
            None => {
                if why.is_empty() {
                    tracing::info!("state {from} -> {to}");
                } else {
                    tracing::info!("state {from} -> {to}: {why}");
                }
            }
        }
    }

    /// Call now and then (every cycle is fine): ends a flapping episode after a quiet time.
    pub fn end_if_quiet(&mut self, now_ns: u64) {
        if let Some(f) = self.flapping
            && now_ns.saturating_sub(self.last_change) > EPISODE_END
        {
            tracing::info!(
                "state settled after {:.1} s of flapping between {} and {} ({} more changes{}{})",
                self.last_change.saturating_sub(f.since) as f64 / 1e9,
                f.between.0,
                f.between.1,
                f.changes,
                if f.why.is_empty() { "" } else { "; " },
                f.why
            );
            self.flapping = None;
            self.in_window = 0;
        }
    }

    /// Whether a flapping episode is going on.
    pub fn flapping(&self) -> bool {
        self.flapping.is_some()
    }
}

/// Deadline misses, announced once per episode with the rate and who was late.
#[derive(Debug, Clone, Default)]
pub struct MissLog {
    second_start: u64,
    in_second: u64,
    episode: Option<(u64, u64)>, // (start, misses)
    last_miss: u64,
}

impl MissLog {
    /// Misses in one second that make an episode ("cannot keep up").
    pub const PER_SECOND: u64 = 10;

    /// Nothing logged yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// `n` misses at `now_ns`, caused by `late` ("the planner", "this stage's own timer").
    pub fn misses(&mut self, n: u64, late: &'static str, now_ns: u64) {
        if n == 0 {
            self.tick(now_ns);
            return;
        }
        self.last_miss = now_ns;
        if now_ns.saturating_sub(self.second_start) > SECOND {
            self.second_start = now_ns;
            self.in_second = 0;
        }
        self.in_second += n;
        match &mut self.episode {
            Some((_, total)) => *total += n,
            None if self.in_second >= Self::PER_SECOND => {
                tracing::warn!(
                    "this host cannot keep up: {} deadline misses within 1 s (late: {late}); \
                     real-time priorities (launch file `rt`) or a quieter host help",
                    self.in_second
                );
                self.episode = Some((now_ns, self.in_second));
            }
            None => {}
        }
    }

    /// Call every cycle: ends an episode after a quiet time.
    pub fn tick(&mut self, now_ns: u64) {
        if let Some((since, total)) = self.episode
            && now_ns.saturating_sub(self.last_miss) > EPISODE_END
        {
            tracing::info!(
                "caught up: {total} deadline misses in {:.1} s",
                self.last_miss.saturating_sub(since) as f64 / 1e9
            );
            self.episode = None;
        }
    }

    /// Whether an episode is going on.
    pub fn behind(&self) -> bool {
        self.episode.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flapping_becomes_one_episode_and_ends_after_a_quiet_time() {
        let mut l = StateLog::new();
        let ms = 1_000_000;
        let mut t = SECOND;
        for i in 0..40 {
            let (a, b) = if i % 2 == 0 {
                (StageState::Running, StageState::Degraded)
            } else {
                (StageState::Degraded, StageState::Running)
            };
            l.change(a, b, "joint commands late", t);
            t += 25 * ms;
        }
        assert!(l.flapping());
        l.end_if_quiet(t + EPISODE_END / 2);
        assert!(l.flapping(), "ended too early");
        l.end_if_quiet(t + EPISODE_END + ms);
        assert!(!l.flapping());
        // Rare changes are no episode.
        let mut r = StateLog::new();
        for i in 0..10 {
            r.change(
                StageState::Running,
                StageState::Degraded,
                "",
                SECOND * (2 + 3 * i),
            );
        }
        assert!(!r.flapping());
    }

    #[test]
    fn misses_make_an_episode_only_past_the_rate() {
        let mut m = MissLog::new();
        let ms = 1_000_000;
        for i in 0..5 {
            m.misses(1, "the planner", SECOND + i * 300 * ms);
        }
        assert!(!m.behind());
        for i in 0..20 {
            m.misses(1, "the planner", 5 * SECOND + i * 10 * ms);
        }
        assert!(m.behind());
        m.tick(5 * SECOND + 200 * ms + EPISODE_END + ms);
        assert!(!m.behind());
    }
}
