//! A fixed-size log-linear histogram of nanosecond values: records in O(1) without allocating,
//! for runs of any length (the `latency` observer runs until Ctrl-C).
//!
//! Values below 128 ns have their own bucket; above, every power of two is split into 64
//! buckets, so a reported percentile is within 1/128 (0.8 %) of the true sample. The count,
//! minimum, maximum and mean are exact. Percentiles are clamped to `[min, max]`, so
//! `p50 <= p99 <= p99.9 <= max` always holds.
//!
//! ```
//! use touchplan_probe::hist::Histogram;
//! let mut h = Histogram::new();
//! for v in 1..=1000u64 {
//!     h.record(v * 1000); // 1 us .. 1 ms
//! }
//! let p50 = h.percentile(0.5);
//! assert!((p50 - 500_000.0).abs() / 500_000.0 < 0.01);
//! assert_eq!(h.max(), 1_000_000);
//! ```

const SUB_BITS: u32 = 7;
const LINEAR: usize = 1 << SUB_BITS; // 128 exact buckets
const HALF: usize = LINEAR / 2; // 64 buckets per power of two above
/// Number of buckets (covers the whole u64 range).
pub const BUCKETS: usize = LINEAR + (64 - SUB_BITS as usize) * HALF;

/// Log-linear histogram of `u64` values (nanoseconds).
#[derive(Clone)]
pub struct Histogram {
    counts: Box<[u64; BUCKETS]>,
    count: u64,
    sum: u128,
    min: u64,
    max: u64,
}

impl std::fmt::Debug for Histogram {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Histogram")
            .field("count", &self.count)
            .field("min", &self.min)
            .field("max", &self.max)
            .finish()
    }
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

fn index(v: u64) -> usize {
    if v < LINEAR as u64 {
        return v as usize;
    }
    let msb = 63 - v.leading_zeros(); // >= SUB_BITS
    let shift = msb - (SUB_BITS - 1); // v >> shift in [64, 128)
    LINEAR + (shift as usize - 1) * HALF + ((v >> shift) as usize - HALF)
}

/// The middle of bucket `i` (its representative value).
fn bucket_mid(i: usize) -> f64 {
    if i < LINEAR {
        return i as f64;
    }
    let shift = (i - LINEAR) / HALF + 1;
    let low = ((((i - LINEAR) % HALF) + HALF) as u128) << shift;
    let width = 1u128 << shift;
    low as f64 + (width as f64 - 1.0) / 2.0
}

impl Histogram {
    /// An empty histogram (allocates its buckets once, here).
    pub fn new() -> Self {
        Self {
            counts: Box::new([0; BUCKETS]),
            count: 0,
            sum: 0,
            min: u64::MAX,
            max: 0,
        }
    }

    /// Records one value. O(1), no allocation.
    pub fn record(&mut self, v: u64) {
        self.counts[index(v)] += 1;
        self.count += 1;
        self.sum += u128::from(v);
        self.min = self.min.min(v);
        self.max = self.max.max(v);
    }

    /// Number of values recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Largest value (0 when empty).
    pub fn max(&self) -> u64 {
        self.max
    }

    /// Smallest value (0 when empty).
    pub fn min(&self) -> u64 {
        if self.count == 0 { 0 } else { self.min }
    }

    /// Mean (NaN when empty).
    pub fn mean(&self) -> f64 {
        if self.count == 0 {
            f64::NAN
        } else {
            self.sum as f64 / self.count as f64
        }
    }

    /// Nearest-rank percentile (`q` in 0..=1), the middle of its bucket clamped to
    /// `[min, max]`; NaN when empty. Scans the buckets (about 3,800): fine once a second.
    pub fn percentile(&self, q: f64) -> f64 {
        if self.count == 0 {
            return f64::NAN;
        }
        let rank = ((q * self.count as f64).ceil() as u64).clamp(1, self.count);
        let mut seen = 0u64;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return bucket_mid(i).clamp(self.min as f64, self.max as f64);
            }
        }
        self.max as f64
    }

    /// Forgets every value.
    pub fn clear(&mut self) {
        self.counts.fill(0);
        self.count = 0;
        self.sum = 0;
        self.min = u64::MAX;
        self.max = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_are_contiguous_and_cover_u64() {
        let mut prev = 0;
        for v in [0u64, 1, 127, 128, 129, 255, 256, 1 << 20, u64::MAX] {
            let i = index(v);
            assert!(i >= prev, "{v}");
            assert!(i < BUCKETS, "{v} -> {i}");
            prev = i;
        }
        assert_eq!(index(u64::MAX), BUCKETS - 1);
        // Every bucket boundary: consecutive values step by at most one bucket.
        for e in 7..63u32 {
            let v = 1u64 << e;
            assert_eq!(index(v), index(v - 1) + 1, "at 2^{e}");
        }
    }

    #[test]
    fn bucket_middle_is_within_the_relative_error_bound() {
        for v in (1..2_000_000u64).step_by(997).chain([u64::MAX / 3]) {
            let m = bucket_mid(index(v));
            let err = (m - v as f64).abs() / v as f64;
            assert!(err <= 1.0 / 128.0 + 1e-12, "v {v} mid {m} err {err}");
        }
    }

    #[test]
    fn percentiles_match_exact_nearest_rank_within_bound() {
        // Oracle: exact nearest-rank percentiles of the same samples (stats::percentile).
        let mut h = Histogram::new();
        let mut rng = 12345u64;
        let mut v = Vec::new();
        for _ in 0..50_000 {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let x = 1_000 + (rng >> 33) % 500_000;
            h.record(x);
            v.push(x as f64);
        }
        v.sort_by(f64::total_cmp);
        for q in [0.5, 0.9, 0.99, 0.999] {
            let exact = crate::stats::percentile(&v, q);
            let got = h.percentile(q);
            assert!(
                (got - exact).abs() / exact < 1.0 / 64.0,
                "q {q}: {got} vs {exact}"
            );
        }
        assert_eq!(h.max() as f64, v[v.len() - 1]);
        assert_eq!(h.min() as f64, v[0]);
        assert_eq!(h.count(), 50_000);
    }

    #[test]
    fn order_holds_and_empty_is_nan() {
        let mut h = Histogram::new();
        assert!(h.percentile(0.5).is_nan());
        h.record(1000);
        assert_eq!(h.percentile(0.5), 1000.0);
        assert_eq!(h.percentile(0.999), 1000.0);
        h.record(5);
        h.record(1_000_000_000);
        assert!(h.percentile(0.5) <= h.percentile(0.99));
        assert!(h.percentile(0.99) <= h.max() as f64);
        h.clear();
        assert_eq!(h.count(), 0);
    }
}
