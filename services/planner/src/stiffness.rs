//! Online estimation of the contact stiffness `c` of eq. (28) ("c is either considered as a
//! design parameter for control or can be estimated online", Sec. IV-C).
//!
//! # Model
//!
//! Eq. (28), `dF_p = -c dx_p`, integrated over one contact: the force along the contact
//! direction is affine in the contact point's displacement along it,
//!
//! ```text
//! F_k = a - c x_k,        x_k = sum_{i <= k} F_hat_i^T (r~_i - r~_{i-1})
//! ```
//!
//! with `r = sum dr_i` the path of the contact point (each cycle's displacement `dr_i` of the
//! cover's material point that is in contact now: the point of eq. (7) where the module resolves
//! it, whose velocity along the normal is the obstacle's deflection rate for a frictionless
//! sliding contact) and `r~` that path passed through the *same* low-pass as the force (the
//! filter stage's Butterworth, Sec. IV-E.5): a linear filter maps the affine relation of the raw
//! signals onto the filtered ones (the constant `a` through the DC gain 1), so the ~82 ms lag of
//! the filtered force does not bias the slope. The displacement is accumulated along the current
//! direction, so a slowly turning contact normal does not show up as motion.
//! `F_k = |F_p|` after the threshold (35) is `|F_sen| - F_th` in contact: the offset goes into
//! `a`, the slope is `c`.
//!
//! # Estimator
//!
//! Recursive least squares with exponential forgetting `lambda` on `theta = [c, a]`,
//! regressor `phi = [-x, 1]`:
//!
//! ```text
//! K = P phi / (lambda + phi^T P phi),  theta += K (F - phi^T theta),  P = (P - K phi^T P) / lambda
//! ```
//!
//! only while in contact (`F_p > min_force`), after the first `settle_s` of the contact (the
//! low-pass still remembers the time before it, when the raw force was 0 and not `a - c x`),
//! and moving (`|x_dot| >= min_speed`: a contact point
//! at rest carries no information on the slope, and forgetting then would only let it go);
//! reset at a new contact after a gap longer than
//! `reset_gap_s`. The estimate is *valid* (enough excitation) when, with the forgetting
//! weights, the displacement's standard deviation is at least `min_excitation`, the estimated
//! standard deviation of `c` (`sqrt(P_cc) s_e`, `s_e^2` the weighted mean square of the a-priori
//! residuals) is below `max_relative_std c`, `c` is within `[c_min, c_max]` and at least
//! `min_samples` samples went in. A valid estimate stays valid (and is kept) after the contact
//! ends, until a new contact resets it. Fixed-size arithmetic only: no allocation.

use nalgebra::{Matrix2, Vector2, Vector3};
use touchplan_filter::{Sos, VectorFilter};

/// Parameters of a [`StiffnessEstimator`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StiffnessSettings {
    /// Forgetting factor per sample, `0 < lambda <= 1` (memory ~ `dt / (1 - lambda)`).
    pub forgetting: f64,
    /// Smallest `|F_p|` (N) at which a sample goes in (the affine model holds in contact only).
    pub min_force: f64,
    /// Smallest weighted standard deviation of the displacement (m) for a valid estimate.
    pub min_excitation: f64,
    /// Largest estimated standard deviation of `c` relative to `c` for a valid estimate.
    pub max_relative_std: f64,
    /// Smallest number of samples of the current contact for a valid estimate.
    pub min_samples: u32,
    /// Plausible range of `c` (N/m).
    pub c_min: f64,
    /// Plausible range of `c` (N/m).
    pub c_max: f64,
    /// A contact starting after a gap longer than this (s) resets the estimate.
    pub reset_gap_s: f64,
    /// Samples with the (filtered) contact point slower than this along the force (m/s) do not
    /// go in (no excitation).
    pub min_speed: f64,
    /// The first samples of a contact, this long (s), do not go in: the low-pass still holds
    /// the time before the contact, when the raw force was zero, not `a - c x` (the filter's
    /// settling time: ~0.26 s to 2 % for the paper's Butterworth).
    pub settle_s: f64,
}

impl Default for StiffnessSettings {
    fn default() -> Self {
        Self {
            forgetting: 0.999,
            min_force: 0.5,
            min_excitation: 0.004,
            max_relative_std: 0.03,
            min_samples: 100,
            c_min: 1.0,
            c_max: 1.0e4,
            reset_gap_s: 0.2,
            min_speed: 0.002,
            settle_s: 0.25,
        }
    }
}

/// Initial covariance of the parameters (uninformative).
const P0: f64 = 1.0e6;

/// One contact's online stiffness estimate (see the module docs).
#[derive(Clone, Debug)]
pub struct StiffnessEstimator {
    settings: StiffnessSettings,
    position: VectorFilter,
    path: Vector3<f64>,
    last_position: Option<Vector3<f64>>,
    theta: Vector2<f64>,
    p: Matrix2<f64>,
    x: f64,
    samples: u32,
    /// Forgetting-weighted sums of 1, x, x^2 and the squared a-priori residual.
    w: f64,
    wx: f64,
    wxx: f64,
    wee: f64,
    /// Time since the last sample in contact (s); infinite before the first.
    gap: f64,
    /// Time in the current contact (s).
    in_contact: f64,
    valid: bool,
    estimate: f64,
}

impl StiffnessEstimator {
    /// An estimator whose position filter is `filter` (the force's low-pass).
    pub fn new(settings: StiffnessSettings, filter: Sos) -> Self {
        Self {
            settings,
            position: VectorFilter::new(filter),
            path: Vector3::zeros(),
            last_position: None,
            theta: Vector2::zeros(),
            p: Matrix2::identity() * P0,
            x: 0.0,
            samples: 0,
            w: 0.0,
            wx: 0.0,
            wxx: 0.0,
            wee: 0.0,
            gap: f64::INFINITY,
            in_contact: 0.0,
            valid: false,
            estimate: f64::NAN,
        }
    }

    /// Forgets everything, the position filter too.
    pub fn reset(&mut self) {
        self.position.reset();
        self.path = Vector3::zeros();
        self.last_position = None;
        self.restart();
        self.gap = f64::INFINITY;
        self.valid = false;
        self.estimate = f64::NAN;
    }

    fn restart(&mut self) {
        self.theta = Vector2::zeros();
        self.p = Matrix2::identity() * P0;
        self.x = 0.0;
        self.samples = 0;
        self.w = 0.0;
        self.wx = 0.0;
        self.wxx = 0.0;
        self.wee = 0.0;
        self.in_contact = 0.0;
    }

    /// One cycle: `displacement` is how far the contact point moved since the last cycle,
    /// world frame (every cycle, in contact or not, so that its filter runs like the force's),
    /// `force` the force on the cover (`F_p`, world frame; zero or `None` without contact), `dt`
    /// the cycle time.
    pub fn update(&mut self, displacement: &Vector3<f64>, force: Option<&Vector3<f64>>, dt: f64) {
        if !displacement.iter().all(|v| v.is_finite()) {
            return;
        }
        self.path += displacement;
        let filtered = self.position.step(self.path);
        let previous = self.last_position.replace(filtered);
        let magnitude = force.map_or(0.0, |f| f.norm());
        let s = self.settings;
        if !(magnitude > s.min_force && magnitude.is_finite()) {
            self.gap += dt;
            return;
        }
        let Some(previous) = previous else {
            return;
        };
        let direction = force.map_or(Vector3::zeros(), |f| f / magnitude);
        if self.gap > s.reset_gap_s {
            // a new contact
            self.restart();
            self.valid = false;
            self.estimate = f64::NAN;
        }
        self.gap = 0.0;
        self.in_contact += dt;
        let dx = direction.dot(&(filtered - previous));
        self.x += dx;
        if self.in_contact < s.settle_s || dx.abs() < s.min_speed * dt {
            // standing still: no information on the slope; forgetting now would only let the
            // old slope information go (the estimate then drifts with the model's errors)
            return;
        }
        let phi = Vector2::new(-self.x, 1.0);
        let lambda = s.forgetting;
        let residual = magnitude - phi.dot(&self.theta);
        let p_phi = self.p * phi;
        let gain = p_phi / (lambda + phi.dot(&p_phi));
        self.theta += gain * residual;
        self.p = (self.p - gain * p_phi.transpose()) / lambda;
        // keep P symmetric against round-off
        let off = 0.5 * (self.p[(0, 1)] + self.p[(1, 0)]);
        self.p[(0, 1)] = off;
        self.p[(1, 0)] = off;
        self.samples = self.samples.saturating_add(1);
        self.w = lambda * self.w + 1.0;
        self.wx = lambda * self.wx + self.x;
        self.wxx = lambda * self.wxx + self.x * self.x;
        self.wee = lambda * self.wee + residual * residual;
        self.judge();
    }

    fn judge(&mut self) {
        let s = self.settings;
        let c = self.theta[0];
        let mean = self.wx / self.w;
        let spread = (self.wxx / self.w - mean * mean).max(0.0).sqrt();
        let residual_rms = (self.wee / self.w).sqrt();
        let c_std = self.p[(0, 0)].max(0.0).sqrt() * residual_rms;
        let valid = self.samples >= s.min_samples
            && spread >= s.min_excitation
            && c.is_finite()
            && c >= s.c_min
            && c <= s.c_max
            && c_std <= s.max_relative_std * c;
        if valid {
            self.valid = true;
            self.estimate = c;
        }
    }

    /// The current estimate of `c` (N/m) if it is valid (enough excitation, see the module
    /// docs); the last valid one after the contact ended.
    pub fn stiffness(&self) -> Option<f64> {
        self.valid.then_some(self.estimate)
    }

    /// The raw RLS parameter `c` of the current contact, valid or not (NaN before a sample).
    pub fn raw(&self) -> f64 {
        if self.samples == 0 {
            f64::NAN
        } else {
            self.theta[0]
        }
    }

    /// Samples of the current contact.
    pub fn samples(&self) -> u32 {
        self.samples
    }

    /// The displacement `x` along the contact direction since the contact began (m).
    pub fn displacement(&self) -> f64 {
        self.x
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn paper_filter() -> Sos {
        Sos::butterworth(8, 10.0, 1000.0).unwrap()
    }

    /// A contact point moving with a smooth profile into a spring `F = c (x0 - x)` along `n`;
    /// the force passes through the same Butterworth low-pass as in the filter stage, then the
    /// threshold offset. The estimate converges to `c` (the spring's, exactly known).
    #[allow(clippy::type_complexity)]
    fn drive(
        c: f64,
        speed: f64,
        seconds: f64,
    ) -> (StiffnessEstimator, Vec<(f64, f64, Option<f64>)>) {
        let n = Vector3::new(0.6, -0.8, 0.0);
        let mut est = StiffnessEstimator::new(StiffnessSettings::default(), paper_filter());
        let mut force_filter = VectorFilter::new(paper_filter());
        let dt = 1e-3;
        let mut trace = Vec::new();
        let x_touch = 0.01; // the spring surface 1 cm ahead
        let mut last: Option<Vector3<f64>> = None;
        for k in 0..(seconds / dt) as usize {
            let t = k as f64 * dt;
            // approach, then a sinusoidal speed profile (like a minimum-jerk line)
            let s = speed * (t - 0.5 * (std::f64::consts::TAU * t).sin() / std::f64::consts::TAU);
            let point = Vector3::new(0.3, 0.2, 1.0) + n * -s + Vector3::new(0.0, 0.0, 0.05 * t);
            let pen = (s - x_touch).max(0.0);
            let raw = n * (c * pen);
            let f = force_filter.step(raw);
            let f_p = if f.norm() > 2.0 {
                f * ((f.norm() - 2.0) / f.norm())
            } else {
                Vector3::zeros()
            };
            let d = last.map_or(Vector3::zeros(), |l| point - l);
            last = Some(point);
            est.update(&d, Some(&f_p), dt);
            trace.push((t, f_p.norm(), est.stiffness()));
        }
        (est, trace)
    }

    #[test]
    fn converges_to_the_spring_stiffness_for_several_values() {
        for c in [30.0, 60.0, 120.0, 500.0] {
            let (est, trace) = drive(c, 0.1, 3.0);
            let got = est.stiffness().expect("valid");
            assert!((got - c).abs() < 0.02 * c, "c = {c}: estimate {got}");
            // invalid before the contact and for its first samples
            let first_valid = trace.iter().find(|(.., v)| v.is_some()).unwrap().0;
            let contact = trace.iter().find(|(_, f, _)| *f > 0.5).unwrap().0;
            assert!(
                first_valid > contact + 0.09,
                "c = {c}: valid at {first_valid} s, contact at {contact} s"
            );
            assert!(
                first_valid < contact + 1.0,
                "c = {c}: valid only at {first_valid} s, contact at {contact} s"
            );
            for (t, _, v) in &trace {
                if let Some(v) = v {
                    assert!((v - c).abs() < 0.1 * c, "c = {c}: {v} at {t} s");
                }
            }
        }
    }

    #[test]
    fn no_contact_and_no_motion_are_never_valid() {
        let mut est = StiffnessEstimator::new(StiffnessSettings::default(), paper_filter());
        let p = Vector3::zeros();
        for _ in 0..2000 {
            est.update(&p, None, 1e-3);
        }
        assert_eq!(est.stiffness(), None);
        // pressed with a constant force without moving: no excitation
        for _ in 0..2000 {
            est.update(&p, Some(&Vector3::new(0.0, 0.0, 5.0)), 1e-3);
        }
        assert_eq!(est.stiffness(), None);
        est.update(&Vector3::new(f64::NAN, 0.0, 0.0), None, 1e-3);
        assert_eq!(est.stiffness(), None);
    }

    #[test]
    fn a_valid_estimate_is_kept_after_the_contact_and_reset_by_a_new_one() {
        let (mut est, _) = drive(60.0, 0.1, 3.0);
        let c = est.stiffness().expect("valid");
        let p = Vector3::zeros();
        for _ in 0..100 {
            est.update(&p, None, 1e-3);
        }
        assert_eq!(est.stiffness(), Some(c), "kept after the contact");
        for _ in 0..300 {
            est.update(&p, None, 1e-3);
        }
        est.update(&p, Some(&Vector3::new(3.0, 0.0, 0.0)), 1e-3);
        assert_eq!(est.stiffness(), None, "a new contact starts over");
        assert_eq!(est.samples(), 0, "at rest: no sample went in");
    }
}
