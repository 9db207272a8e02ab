//! SI joint values <-> drive counts.
//!
//! ```text
//! counts       = round(sign * (q - offset) * counts_per_unit)   (saturated to i32)
//! counts_per_s = round(sign * q_dot * counts_per_unit)          (saturated to i32)
//! q            = sign * counts / counts_per_unit + offset
//! q_dot        = sign * counts_per_s / counts_per_unit
//! ```
//!
//! Rounding is to the nearest count (half away from zero); values past the i32 range saturate.
//! A non-finite input maps to 0 counts (the ethercat stage never passes one).
//!
//! ```
//! use touchplan_drive::scaling::Scaling;
//! let s = Scaling::new(1000.0, -1, 0.5);
//! assert_eq!(s.position_to_counts(0.75), -250);
//! assert_eq!(s.position_from_counts(-250), 0.75);
//! assert_eq!(s.velocity_to_counts(1e12), i32::MIN);
//! ```

/// The scaling of one drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scaling {
    counts_per_unit: f64,
    sign: f64,
    offset: f64,
}

impl Default for Scaling {
    fn default() -> Self {
        Self::new(1.0, 1, 0.0)
    }
}

/// Rounds to the nearest integer and saturates to i32; NaN gives 0.
pub fn saturate_i32(x: f64) -> i32 {
    // `as` saturates and maps NaN to 0; round() rounds half away from zero.
    x.round() as i32
}

impl Scaling {
    /// `counts_per_unit` > 0, `sign` +1 or -1 (anything negative is -1), `offset` in SI.
    pub fn new(counts_per_unit: f64, sign: i8, offset: f64) -> Self {
        Self {
            counts_per_unit,
            sign: if sign < 0 { -1.0 } else { 1.0 },
            offset,
        }
    }

    /// Joint position (m or rad) -> counts.
    pub fn position_to_counts(&self, q: f64) -> i32 {
        saturate_i32(self.sign * (q - self.offset) * self.counts_per_unit)
    }

    /// Counts -> joint position (m or rad).
    pub fn position_from_counts(&self, counts: i32) -> f64 {
        self.sign * f64::from(counts) / self.counts_per_unit + self.offset
    }

    /// Joint velocity (m/s or rad/s) -> counts/s.
    pub fn velocity_to_counts(&self, qd: f64) -> i32 {
        saturate_i32(self.sign * qd * self.counts_per_unit)
    }

    /// Counts/s -> joint velocity (m/s or rad/s).
    pub fn velocity_from_counts(&self, counts_per_s: i32) -> f64 {
        self.sign * f64::from(counts_per_s) / self.counts_per_unit
    }

    /// One count in SI units (the quantization step).
    pub fn resolution(&self) -> f64 {
        1.0 / self.counts_per_unit
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_within_half_a_count() {
        for (cpu, sign, off) in [(1e6, 1, 0.0), (8344302.68, -1, 0.3), (4172151.34, 1, -1.2)] {
            let s = Scaling::new(cpu, sign, off);
            for i in -100..=100 {
                let q = f64::from(i) * 0.0271 + 0.001;
                let c = s.position_to_counts(q);
                assert!((s.position_from_counts(c) - q).abs() <= 0.5 / cpu + 1e-12);
                let v = f64::from(i) * 0.0173;
                let cv = s.velocity_to_counts(v);
                assert!((s.velocity_from_counts(cv) - v).abs() <= 0.5 / cpu + 1e-12);
            }
        }
    }

    #[test]
    fn sign_offset_and_rounding() {
        let s = Scaling::new(10.0, -1, 1.0);
        assert_eq!(s.position_to_counts(1.0), 0);
        assert_eq!(s.position_to_counts(2.0), -10);
        assert_eq!(s.position_to_counts(1.04), 0);
        assert_eq!(s.position_to_counts(1.05), -1); // half away from zero
        assert_eq!(s.velocity_to_counts(0.26), -3);
        assert_eq!(s.velocity_from_counts(-3), 0.3);
    }

    #[test]
    fn saturates_and_never_passes_nan() {
        let s = Scaling::new(1e9, 1, 0.0);
        assert_eq!(s.position_to_counts(10.0), i32::MAX);
        assert_eq!(s.position_to_counts(-10.0), i32::MIN);
        assert_eq!(s.velocity_to_counts(f64::INFINITY), i32::MAX);
        assert_eq!(s.velocity_to_counts(f64::NAN), 0);
        assert_eq!(saturate_i32(2_147_483_647.4), i32::MAX);
        assert_eq!(saturate_i32(-2.5), -3);
    }
}
