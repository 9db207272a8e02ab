//! Stateless extensions of section IV-E: the nullspace velocity limitation (IV-E.3) and a
//! smooth blend weight (the onset of the combined controller's task-space input,
//! [`crate::combined`]). The force threshold, eq. (35), is the filter stage's
//! (`touchplan_filter::threshold`); the planner uses the `F_p` it publishes.
//!
//! The stateful extensions (continuous feedforward, integral transition, `k -> 0` guard) live
//! in [`crate::feedback`].

use crate::types::JointVector;

/// Nullspace velocity limitation (IV-E.3): the factor `s in (0, 1]` by which the whole
/// nullspace feedback velocity `v = N_w u_n,q` must be scaled so that no joint exceeds its
/// limit (`|s v_i| <= limit_i`). Scaling the whole vector keeps its direction.
///
/// `limits` holds `q_dot_n,max` per joint (2 m/s prismatic, 2 rad/s revolute in the paper);
/// joints with a zero limit (inactive joints) are ignored. A non-finite `v` gives `s = 0`.
///
/// ```
/// use touchplan_planner::extensions::nullspace_scale;
/// use touchplan_planner::JointVector;
/// let mut v = JointVector::zeros();
/// v[0] = 1.0; v[1] = -4.0;
/// let limits = JointVector::from_element(2.0);
/// assert_eq!(nullspace_scale(&v, &limits), 0.5);
/// ```
pub fn nullspace_scale(v: &JointVector, limits: &JointVector) -> f64 {
    // one test for all entries, without a branch per entry
    if v.iter().fold(false, |bad, x| bad | !x.is_finite()) {
        return 0.0;
    }
    let mut s: f64 = 1.0;
    for (vi, li) in v.iter().zip(limits.iter()) {
        if *li > 0.0 && vi.abs() > *li {
            s = s.min(li / vi.abs());
        }
    }
    s
}

/// A smooth blend weight: 0 below `limit`, 1 above
/// `limit + width`, a C1 smoothstep `3x^2 - 2x^3` in between (a step if `width == 0`).
pub fn blend_weight(force: f64, limit: f64, width: f64) -> f64 {
    if width <= 0.0 {
        return if force > limit { 1.0 } else { 0.0 };
    }
    let x = ((force - limit) / width).clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn limiter_bounds_each_joint_and_keeps_direction() {
        let mut limits = JointVector::zeros();
        for i in 0..9 {
            limits[i] = 2.0;
        }
        let mut v = JointVector::zeros();
        v[0] = 0.5; // prismatic
        v[3] = -7.0;
        v[5] = 3.0;
        v[12] = 100.0; // inactive joint with zero limit: ignored
        let s = nullspace_scale(&v, &limits);
        assert!((s - 2.0 / 7.0).abs() < 1e-15);
        let scaled = v * s;
        for i in 0..9 {
            assert!(scaled[i].abs() <= limits[i] + 1e-12);
        }
        assert_eq!(nullspace_scale(&(v * 0.1), &limits), 1.0);
        let mut bad = v;
        bad[1] = f64::NAN;
        assert_eq!(nullspace_scale(&bad, &limits), 0.0);
    }

    #[test]
    fn blend_is_smooth() {
        assert_eq!(blend_weight(9.0, 10.0, 2.0), 0.0);
        assert_eq!(blend_weight(11.0, 10.0, 2.0), 0.5);
        assert_eq!(blend_weight(12.5, 10.0, 2.0), 1.0);
        assert_eq!(blend_weight(10.5, 10.0, 0.0), 1.0);
    }
}
