//! [`Staleness`]: is the newest complete reading too old to use?

use std::time::Duration;

/// Tracks the time of the last complete reading against a maximum age.
///
/// Times are monotonic timestamps as [`Duration`]s since any fixed epoch (e.g.
/// `CLOCK_MONOTONIC` nanoseconds of the sample headers via `Duration::from_nanos`).
/// Before the first reading the module counts as stale.
///
/// ```
/// use std::time::Duration;
/// use touchplan_tactile::Staleness;
/// let ms = Duration::from_millis;
/// let mut s = Staleness::new(ms(12));
/// assert!(s.is_stale(ms(0)));
/// s.update(ms(100));
/// assert!(!s.is_stale(ms(112)));
/// assert!(s.is_stale(ms(113)));
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Staleness {
    max_age: Duration,
    last: Option<Duration>,
}

impl Staleness {
    /// A tracker that says stale once the last reading is older than `max_age`.
    pub fn new(max_age: Duration) -> Self {
        Self {
            max_age,
            last: None,
        }
    }

    /// The configured maximum age.
    pub fn max_age(&self) -> Duration {
        self.max_age
    }

    /// Records a complete reading at `now`.
    pub fn update(&mut self, now: Duration) {
        self.last = Some(now);
    }

    /// Time of the last complete reading.
    pub fn last(&self) -> Option<Duration> {
        self.last
    }

    /// Age of the last reading at `now` (zero if `now` is before it), `None` before the first.
    pub fn age(&self, now: Duration) -> Option<Duration> {
        self.last.map(|t| now.saturating_sub(t))
    }

    /// `true` before the first reading or when the last one is older than the maximum age.
    pub fn is_stale(&self, now: Duration) -> bool {
        self.age(now).is_none_or(|age| age > self.max_age)
    }

    /// Forgets the last reading (stale until the next).
    pub fn reset(&mut self) {
        self.last = None;
    }
}
