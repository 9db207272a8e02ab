//! The force threshold, eq. (35).

use nalgebra::Vector3;

/// Eq. (35): the internal contact force `F_p` from the sensor force `F_sen` and the threshold
/// `F_th`:
///
/// ```text
/// F_p = 0                                          if |F_sen| <= F_th
/// F_p = F_sen / |F_sen| * (|F_sen| - F_th)         if |F_sen| >  F_th
/// ```
///
/// Continuous at `|F_sen| = F_th` (both branches give 0 there); keeps the direction and takes
/// `F_th` off the magnitude. A non-finite input (or one whose norm overflows) gives zero: no
/// NaN is passed on. `f_th` is expected finite and `>= 0` (checked by the configuration); with
/// `f_th = 0` the force passes through unchanged.
///
/// ```
/// use nalgebra::Vector3;
/// use touchplan_filter::threshold;
///
/// assert_eq!(threshold(Vector3::new(1.5, 0.0, 0.0), 2.0), Vector3::zeros());
/// assert_eq!(threshold(Vector3::new(0.0, 5.0, 0.0), 2.0), Vector3::new(0.0, 3.0, 0.0));
/// ```
#[inline]
pub fn threshold(f_sen: Vector3<f64>, f_th: f64) -> Vector3<f64> {
    let norm = f_sen.norm();
    if !norm.is_finite() || norm <= f_th {
        return Vector3::zeros();
    }
    (f_sen / norm) * (norm - f_th)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn below_and_at_threshold_is_zero() {
        let f_th = 2.0;
        assert_eq!(threshold(Vector3::zeros(), f_th), Vector3::zeros());
        assert_eq!(
            threshold(Vector3::new(1.0, 1.0, 1.0), f_th),
            Vector3::zeros()
        );
        assert_eq!(
            threshold(Vector3::new(0.0, 0.0, -2.0), f_th),
            Vector3::zeros()
        );
    }

    #[test]
    fn above_threshold_keeps_direction_and_subtracts_f_th() {
        let f = Vector3::new(3.0, -4.0, 12.0); // |f| = 13
        let p = threshold(f, 2.0);
        assert!((p.norm() - 11.0).abs() < 1e-12);
        assert!((p.normalize() - f.normalize()).norm() < 1e-15);
        assert!((threshold(f, 0.0) - f).norm() < 1e-14);
    }

    #[test]
    fn continuous_at_threshold() {
        let dir = Vector3::new(1.0, 2.0, -2.0) / 3.0;
        let f_th = 2.0;
        let mut prev = 0.0;
        for i in 0..=2000 {
            let m = f_th - 1e-3 + i as f64 * 1e-6;
            let p = threshold(dir * m, f_th).norm();
            let expect = (m - f_th).max(0.0);
            assert!((p - expect).abs() < 1e-12, "{m}: {p}");
            // Monotone and 1-Lipschitz in the magnitude.
            assert!(p >= prev && p - prev <= 1e-6 + 1e-12);
            prev = p;
        }
    }

    #[test]
    fn non_finite_gives_zero() {
        for f in [
            Vector3::new(f64::NAN, 0.0, 0.0),
            Vector3::new(0.0, f64::INFINITY, 0.0),
            Vector3::new(1e300, 1e300, 1e300),
        ] {
            assert_eq!(threshold(f, 2.0), Vector3::zeros());
        }
    }
}
