//! [`DirectionFilter`]: limits the rotation rate of the unit force vector (Sec. IV-E.5: "this
//! direction-filter basically limits the change rate of the normalized force vector").

use nalgebra::Vector3;

/// Forces with a norm at or below this (N) carry no direction: the filter holds the last one.
pub const ZERO_FORCE_EPSILON_N: f64 = 1e-9;

/// Below this `|d x u|` (the sine of the angle between the held direction `d` and the new
/// direction `u`) with `d . u < 0`, the two are taken as antipodal and the rotation axis is
/// the fixed choice documented on [`DirectionFilter`].
pub const ANTIPODAL_SIN_EPSILON: f64 = 1e-9;

/// Why a [`DirectionFilter`] could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DirectionError {
    /// The rate limit is NaN, zero or negative.
    #[error("omega_max_rad_s: must be > 0 (inf disables the limit), got {omega_max_rad_s}")]
    OmegaMax {
        /// The rate asked for.
        omega_max_rad_s: f64,
    },
    /// The sample rate is not finite and positive.
    #[error("sample_rate_hz: must be finite and > 0, got {sample_rate_hz}")]
    SampleRate {
        /// The rate asked for.
        sample_rate_hz: f64,
    },
}

/// Rate limit on the direction of a force vector.
///
/// The filter holds a unit direction `d`. Each step, with input `f` (magnitude `m = |f|`,
/// direction `u = f / m`):
///
/// - `m <= ZERO_FORCE_EPSILON_N` (no force): `d` is held; the output is `m * d`, i.e. (nearly)
///   zero, with the input's magnitude. Before any direction is known the input is passed
///   through.
/// - first force after [`DirectionFilter::new`] or [`DirectionFilter::reset`]: `d = u` at once.
/// - otherwise the angle `theta = atan2(|d x u|, d . u)` ([`angle_between`]; not `acos`, which
///   loses precision near 0 and pi); if `theta <= omega_max * dt`, `d = u`; else `d` turns
///   towards `u` by exactly `omega_max * dt`, about the axis `d x u`. (The step compares the
///   same `(|d x u|, d . u)` pair with `omega_max * dt` by a sign test instead of calling
///   `atan2`: same decision, a quarter of the cost.)
/// - antipodal (`|d x u| < ANTIPODAL_SIN_EPSILON` and `d . u < 0`): `d x u` has no direction,
///   so the rotation axis is `d x e_k`, where `e_k` is the world axis least aligned with `d`
///   (smallest `|d_k|`, the lowest index on a tie): `d` turns towards `e_k`'s component
///   orthogonal to `d`. The same flip therefore always takes the same path.
/// - a non-finite input is rejected: state unchanged, the previous output returned.
///
/// The output is `m * d`: the low-passed magnitude with the rate-limited direction.
///
/// ```
/// use nalgebra::Vector3;
/// use touchplan_filter::DirectionFilter;
///
/// // 1 rad/s at 1 kHz: at most 1 mrad per step.
/// let mut d = DirectionFilter::new(1.0, 1000.0)?;
/// d.step(Vector3::new(2.0, 0.0, 0.0));
/// let y = d.step(Vector3::new(0.0, 2.0, 0.0));
/// assert!((y.norm() - 2.0).abs() < 1e-12);
/// assert!((y.y.atan2(y.x) - 1e-3).abs() < 1e-12);
/// # Ok::<(), touchplan_filter::DirectionError>(())
/// ```
#[derive(Clone, Debug)]
pub struct DirectionFilter {
    omega_max_rad_s: f64,
    max_step_rad: f64,
    cos_step: f64,
    sin_step: f64,
    /// False when one step may turn by pi or more (no limit in effect).
    limited: bool,
    direction: Vector3<f64>,
    has_direction: bool,
    last_output: Vector3<f64>,
}

impl DirectionFilter {
    /// A filter turning the direction by at most `omega_max_rad_s / sample_rate_hz` radians per
    /// step. `omega_max_rad_s = inf` passes every direction through unchanged.
    pub fn new(omega_max_rad_s: f64, sample_rate_hz: f64) -> Result<Self, DirectionError> {
        if omega_max_rad_s.is_nan() || omega_max_rad_s <= 0.0 {
            return Err(DirectionError::OmegaMax { omega_max_rad_s });
        }
        if !(sample_rate_hz.is_finite() && sample_rate_hz > 0.0) {
            return Err(DirectionError::SampleRate { sample_rate_hz });
        }
        let max_step_rad = omega_max_rad_s / sample_rate_hz;
        let limited = max_step_rad < std::f64::consts::PI;
        let (sin_step, cos_step) = if limited {
            max_step_rad.sin_cos()
        } else {
            (0.0, 1.0)
        };
        Ok(Self {
            omega_max_rad_s,
            max_step_rad,
            cos_step,
            sin_step,
            limited,
            direction: Vector3::zeros(),
            has_direction: false,
            last_output: Vector3::zeros(),
        })
    }

    /// The rate limit (rad/s).
    pub fn omega_max_rad_s(&self) -> f64 {
        self.omega_max_rad_s
    }

    /// The largest rotation per step (rad).
    pub fn max_step_rad(&self) -> f64 {
        self.max_step_rad
    }

    /// The held unit direction, if a force has been seen since the last reset.
    pub fn direction(&self) -> Option<Vector3<f64>> {
        self.has_direction.then_some(self.direction)
    }

    /// Forgets the direction: the next non-zero force sets it directly.
    pub fn reset(&mut self) {
        self.direction = Vector3::zeros();
        self.has_direction = false;
        self.last_output = Vector3::zeros();
    }

    /// One step; see the type's documentation for the rules.
    #[inline]
    pub fn step(&mut self, f: Vector3<f64>) -> Vector3<f64> {
        if !(f.x.is_finite() && f.y.is_finite() && f.z.is_finite()) {
            return self.last_output;
        }
        let m = f.norm();
        if !m.is_finite() {
            // Components so large that the norm overflows: no usable direction.
            return self.last_output;
        }
        let out = if m <= ZERO_FORCE_EPSILON_N {
            if self.has_direction {
                self.direction * m
            } else {
                f
            }
        } else {
            let u = f / m;
            if self.has_direction {
                self.direction = self.turn_towards(u);
            } else {
                self.direction = u;
                self.has_direction = true;
            }
            self.direction * m
        };
        self.last_output = out;
        out
    }

    /// The held direction turned towards `u` by at most one step.
    #[inline]
    fn turn_towards(&self, u: Vector3<f64>) -> Vector3<f64> {
        let d = self.direction;
        let cross = d.cross(&u);
        let sin = cross.norm();
        let cos = d.dot(&u);
        // theta = atan2(sin, cos) <= max_step, decided without evaluating atan2: for
        // theta in [0, pi] and max_step in (0, pi), theta > max_step exactly when
        // sin(theta - max_step) > 0, i.e. sin * cos(max_step) - cos * sin(max_step) > 0 (both
        // sides scale with |d||u|, so rounding in the norms does not move the decision).
        // Same angle as atan2 (precise near 0 and pi, unlike acos), about 4x cheaper.
        if !self.limited || sin * self.cos_step - cos * self.sin_step <= 0.0 {
            return u;
        }
        // Unit vector orthogonal to d in the plane of rotation: d' = d cos + w sin.
        let w = if sin < ANTIPODAL_SIN_EPSILON && cos < 0.0 {
            let k = least_aligned_axis(&d);
            let w = k - d * d.dot(&k);
            w / w.norm()
        } else {
            // u's component orthogonal to d, |u - d (d.u)| = |d x u| = sin.
            (u - d * cos) / sin
        };
        let turned = d * self.cos_step + w * self.sin_step;
        turned / turned.norm()
    }
}

/// The angle between two vectors, `atan2(|a x b|, a . b)` in `[0, pi]` (precise near 0 and pi,
/// unlike `acos` of the normalised dot product). The angle [`DirectionFilter`] limits.
pub fn angle_between(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

/// The world axis least aligned with `d` (smallest `|d_k|`, lowest index on a tie).
fn least_aligned_axis(d: &Vector3<f64>) -> Vector3<f64> {
    let a = d.abs();
    let k = if a.x <= a.y && a.x <= a.z {
        0
    } else if a.y <= a.z {
        1
    } else {
        2
    };
    let mut e = Vector3::zeros();
    e[k] = 1.0;
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    fn angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
        angle_between(a, b)
    }

    #[test]
    fn turns_exactly_when_the_angle_exceeds_one_step() {
        // Around the decision boundary: below one step the input is taken as is, above it the
        // output is exactly one step from the held direction.
        let step = 0.01;
        for k in [-3.0, -1.0, -1e-6, 1e-6, 1.0, 3.0] {
            let theta: f64 = step + k * 1e-4;
            let mut d = DirectionFilter::new(step * 1000.0, 1000.0).expect("valid");
            d.step(Vector3::x());
            let u = Vector3::new(theta.cos(), theta.sin(), 0.0);
            let y = d.step(u);
            if theta <= step {
                assert_eq!(y, u, "theta {theta}");
            } else {
                assert!(
                    (angle(&Vector3::x(), &y) - step).abs() < 1e-14,
                    "theta {theta}"
                );
            }
        }
        // A limit of pi per step or more turns at once, even for an antipodal flip.
        let mut d = DirectionFilter::new(4000.0, 1000.0).expect("valid");
        d.step(Vector3::z());
        assert_eq!(d.step(-Vector3::z()), -Vector3::z());
    }

    #[test]
    fn rejects_bad_rates() {
        for w in [0.0, -1.0, f64::NAN] {
            assert!(matches!(
                DirectionFilter::new(w, 1000.0),
                Err(DirectionError::OmegaMax { .. })
            ));
        }
        for fs in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                DirectionFilter::new(1.0, fs),
                Err(DirectionError::SampleRate { .. })
            ));
        }
        let mut unlimited = DirectionFilter::new(f64::INFINITY, 1000.0).expect("inf allowed");
        unlimited.step(Vector3::x());
        let y = unlimited.step(-Vector3::x() * 3.0);
        assert_eq!(y, -Vector3::x() * 3.0);
    }

    #[test]
    fn first_force_sets_direction_directly() {
        let mut d = DirectionFilter::new(1.0, 1000.0).expect("valid");
        assert_eq!(d.direction(), None);
        let f = Vector3::new(0.0, -3.0, 4.0);
        assert_eq!(d.step(f), f);
        assert_eq!(d.direction(), Some(Vector3::new(0.0, -0.6, 0.8)));
    }

    #[test]
    fn rate_limit_is_respected_exactly() {
        let omega = 2.0 * std::f64::consts::PI;
        let mut d = DirectionFilter::new(omega, 1000.0).expect("valid");
        let step = omega / 1000.0;
        d.step(Vector3::new(1.0, 0.0, 0.0));
        let target = Vector3::new(-0.3, 0.9, 0.4);
        let total = angle(&Vector3::x(), &target);
        let n_full = (total / step).floor() as usize;
        let mut prev = Vector3::x();
        for i in 0..n_full {
            let y = d.step(target * 5.0);
            assert!((y.norm() - 5.0 * target.norm()).abs() < 1e-12);
            let dir = y / y.norm();
            let a = angle(&prev, &dir);
            assert!((a - step).abs() < 1e-12, "step {i}: {a} vs {step}");
            // Stays in the plane spanned by the start and the target.
            let normal = Vector3::x().cross(&target).normalize();
            assert!(dir.dot(&normal).abs() < 1e-12);
            prev = dir;
        }
        // The remainder is smaller than one step: reached exactly.
        let y = d.step(target * 5.0);
        assert!(angle(&prev, &(y / y.norm())) <= step + 1e-12);
        assert!((y - target * 5.0).norm() < 1e-12);
    }

    #[test]
    fn zero_force_holds_direction() {
        let mut d = DirectionFilter::new(1.0, 1000.0).expect("valid");
        // Nothing known yet: zero passes through.
        assert_eq!(d.step(Vector3::zeros()), Vector3::zeros());
        assert_eq!(d.direction(), None);
        d.step(Vector3::new(0.0, 0.0, 2.0));
        let y = d.step(Vector3::zeros());
        assert_eq!(y, Vector3::zeros());
        let tiny = Vector3::new(1e-10, 0.0, 0.0);
        let y = d.step(tiny);
        assert!((y.norm() - 1e-10).abs() < 1e-20);
        assert_eq!(d.direction(), Some(Vector3::z()));
        // Force returns along z: no rotation needed.
        assert_eq!(
            d.step(Vector3::new(0.0, 0.0, 1.0)),
            Vector3::new(0.0, 0.0, 1.0)
        );
    }

    #[test]
    fn antipodal_flip_is_deterministic() {
        let dirs = [
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(0.6, 0.0, 0.8),
            Vector3::new(1.0, 1.0, 1.0).normalize(),
        ];
        for start in dirs {
            let run = || {
                let mut d = DirectionFilter::new(1.0, 1000.0).expect("valid");
                d.step(start);
                let mut out = [Vector3::zeros(); 20];
                for o in &mut out {
                    *o = d.step(-start);
                }
                out
            };
            let a = run();
            let b = run();
            assert_eq!(a, b);
            // First step: exactly one step off the start, towards the least-aligned axis.
            let e = least_aligned_axis(&start);
            let w = (e - start * start.dot(&e)).normalize();
            let expect = start * 1e-3f64.cos() + w * 1e-3f64.sin();
            assert!((a[0] - expect).norm() < 1e-12, "{start:?}: {:?}", a[0]);
            // And then keeps turning in one plane, one step each time.
            for i in 1..a.len() {
                assert!((angle(&a[i - 1], &a[i]) - 1e-3).abs() < 1e-12);
                assert!(a[i].dot(&start.cross(&w)).abs() < 1e-12);
            }
        }
        assert_eq!(
            least_aligned_axis(&Vector3::new(1.0, 0.0, 0.0)),
            Vector3::y()
        );
        assert_eq!(
            least_aligned_axis(&Vector3::new(0.0, 0.0, 1.0)),
            Vector3::x()
        );
        assert_eq!(
            least_aligned_axis(&Vector3::new(0.6, 0.0, 0.8)),
            Vector3::y()
        );
    }

    #[test]
    fn non_finite_input_holds_output() {
        let mut d = DirectionFilter::new(1.0, 1000.0).expect("valid");
        assert_eq!(d.step(Vector3::new(f64::NAN, 0.0, 0.0)), Vector3::zeros());
        let y = d.step(Vector3::new(1.0, 2.0, 3.0));
        assert_eq!(d.step(Vector3::new(1.0, f64::INFINITY, 3.0)), y);
        assert_eq!(d.step(Vector3::new(1e300, 1e300, 0.0)), y);
        d.reset();
        assert_eq!(d.direction(), None);
    }

    #[test]
    fn outputs_stay_finite_and_unit_for_random_inputs() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut d = DirectionFilter::new(3.0, 1000.0).expect("valid");
        let mut prev: Option<Vector3<f64>> = None;
        for _ in 0..20_000 {
            let scale = if rng.random_bool(0.05) { 0.0 } else { 10.0 };
            let f = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            ) * scale;
            let y = d.step(f);
            assert!(y.iter().all(|c| c.is_finite()));
            assert!((y.norm() - f.norm()).abs() < 1e-9);
            let dir = d.direction().expect("seen a force");
            assert!((dir.norm() - 1.0).abs() < 1e-12);
            if let Some(p) = prev {
                assert!(angle(&p, &dir) <= 3e-3 + 1e-12);
            }
            prev = Some(dir);
        }
    }
}
