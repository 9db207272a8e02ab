//! [`RateLimit`]: at most one sample per period, by the samples' own stamps, so that a 1 kHz
//! topic limited to 100 Hz forwards every tenth sample exactly, without drift, whatever the
//! bridge's own timing.

/// Decides which samples of a stream are due.
#[derive(Debug, Clone, Copy)]
pub struct RateLimit {
    period_ns: u64,
    next_due_ns: u64,
}

impl RateLimit {
    /// One sample per `period_ns` (0: every sample).
    pub fn new(period_ns: u64) -> Self {
        Self {
            period_ns,
            next_due_ns: 0,
        }
    }

    /// Whether a sample stamped `t_ns` is due; if so it counts as forwarded.
    pub fn due(&mut self, t_ns: u64) -> bool {
        if self.period_ns == 0 {
            return true;
        }
        if t_ns < self.next_due_ns {
            return false;
        }
        // The next one a period after this one's slot; after a gap (or at the start), a
        // period after this sample.
        let slot = self.next_due_ns.saturating_add(self.period_ns);
        self.next_due_ns = if slot > t_ns {
            slot
        } else {
            t_ns + self.period_ns
        };
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_1khz_stream_limited_to_100hz_keeps_every_tenth_sample() {
        let mut r = RateLimit::new(10_000_000);
        // 1 kHz with +-200 us jitter.
        let kept: Vec<u64> = (0..1000u64)
            .filter(|k| {
                let jitter = [0i64, 150_000, -200_000, 90_000][(*k % 4) as usize];
                let t = (1_000_000_000 + k * 1_000_000) as i64 + jitter;
                r.due(t as u64)
            })
            .collect();
        assert_eq!(kept.len(), 100, "{kept:?}");
        // One per 10 ms slot, no drift: the kept indices step by 10 (jitter moves none).
        for w in kept.windows(2) {
            assert!((9..=11).contains(&(w[1] - w[0])), "{kept:?}");
        }
    }

    #[test]
    fn full_rate_keeps_everything_and_a_gap_resynchronizes() {
        let mut all = RateLimit::new(0);
        assert!((0..10).all(|k| all.due(k)));
        let mut r = RateLimit::new(10);
        assert!(r.due(100));
        assert!(!r.due(105));
        assert!(r.due(110));
        // A long gap: the next is due a period after the sample that ended it, not at once
        // again for every slot missed.
        assert!(r.due(1000));
        assert!(!r.due(1005));
        assert!(r.due(1010));
    }
}
