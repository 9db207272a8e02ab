//! The combined nullspace + task-space controller (Sec. IV-D: "a combination of nullspace- and
//! task- / joint-space controllers is possible ... relaxing the task-space position, e.g. when
//! the contact force exceeds a pre-defined limit"; the paper's outlook, Sec. VI).
//!
//! The nullspace feedback law (31) runs as in the nullspace controller (with its limiter). The
//! task-space input `u_t` of eq. (15) is added only for what the nullspace cannot do: it holds
//! the contact force at or below a limit `F_lim`, and it deviates the end effector from its
//! path by a bounded distance only.
//!
//! # The task-space law
//!
//! With eqs. (23) and (28) the force rate is `F_dot_p = -c x_dot_p`, and the contact-point
//! velocity along `F_hat_p` is
//!
//! ```text
//! x_dot_p = x_rest - k_t u_t,     x_rest = x_dot_p,d,eff - k_n u_n                     (23)
//! ```
//!
//! where `k_n u_n` is what the (limited, `k -> 0` guarded) nullspace input actually delivers
//! this cycle: `c k_n u_n` is the force rate the nullspace *achieves*. When the nullspace runs
//! out (`k_n -> 0`, or the limiter saturates), `x_rest` is whatever the path does to the contact.
//! The task-space input makes the excess `e = F_p - F_lim` follow first-order dynamics
//! `e_dot = -e / T_r` (feedback linearisation of (29), like (31) with the target dynamics of
//! order one), but it may only *relieve* the contact, never push into it:
//!
//! ```text
//! r_t = s(F_p) min(x_rest - (F_p - F_lim) / (c T_r), 0),      u_t = r_t / k_t            (29)
//! ```
//!
//! So the task space does nothing while the nullspace (or the path itself) keeps the force below
//! the limit and moves the contact point away at least as fast as the target dynamics ask; it
//! takes exactly the deficit between the force rate needed and the force rate the nullspace
//! achieves. Below the limit (`e < 0`) it lets the contact point approach at most at
//! `|e| / (c T_r)`: the path returns to its line only as far as the force limit allows.
//! `s(F_p)` ramps smoothly from 0 at `F_p = 0` to 1 at `F_p = F_on` (C1 smoothstep), so the input
//! is continuous when a contact starts or ends, and zero without contact: then the drift
//! compensation of eq. (8) brings the end effector back to its line (`|w_d - w|` decays with
//! `e^(-beta t)`).
//!
//! # The deviation bound
//!
//! With `J_w J_w# = I`, eq. (15) gives for the task error `e_w = w_d - w`
//!
//! ```text
//! e_dot_w = -beta e_w + u_t,w
//! ```
//!
//! so `|u_t,w| <= beta d_max` keeps `|e_w| <= d_max` for all time once it holds
//! (`d/dt |e_w|^2 = 2 e_w^T (-beta e_w + u_t,w) <= 2 beta |e_w| (d_max - |e_w|) <= 0` on the
//! boundary). [`Relaxation::bound`] scales the summed task-space input of all contacts to that
//! norm, keeping its direction. The deviation bound is hard; the force limit is what the
//! controller aims at within it (an obstacle that needs more than `d_max` of relaxation keeps a
//! higher force).

use nalgebra::Vector3;

use crate::extensions::blend_weight;

/// Parameters of the task-space relaxation of the combined controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Relaxation {
    /// `F_lim`: the force (after the threshold (35)) the task space holds the contact at or
    /// below, N.
    pub force_limit: f64,
    /// `T_r`: time constant of the excess force's decay, s.
    pub time_constant: f64,
    /// `F_on`: the task input ramps in from `F_p = 0` to `F_p = F_on`, N (0: a step).
    pub onset: f64,
    /// `d_max`: the largest deviation of the end effector from its path, m.
    pub max_deviation: f64,
}

impl Default for Relaxation {
    fn default() -> Self {
        Self {
            force_limit: 3.0,
            time_constant: 0.2,
            onset: 1.0,
            max_deviation: 0.15,
        }
    }
}

impl Relaxation {
    /// The contact-space velocity `r_t = k_t u_t` the task space must deliver (<= 0: away from
    /// the obstacle), for the force `force = |F_p|`, the stiffness `c` of eq. (28) and the
    /// contact-point velocity `x_rest` (eq. (23) without the task input). 0 without contact.
    pub fn demand(&self, force: f64, c: f64, x_rest: f64) -> f64 {
        if !(force > 0.0 && force.is_finite() && c > 0.0 && x_rest.is_finite()) {
            return 0.0;
        }
        let wanted = (force - self.force_limit) / (c * self.time_constant);
        blend_weight(force, 0.0, self.onset) * (x_rest - wanted).min(0.0)
    }

    /// The summed task-space input `u_t,w` scaled to at most `beta d_max` (direction kept), and
    /// the factor applied (1: not scaled). A non-finite input gives zero.
    pub fn bound(&self, u_t_w: &Vector3<f64>, beta: f64) -> (Vector3<f64>, f64) {
        let n = u_t_w.norm();
        if !n.is_finite() {
            return (Vector3::zeros(), 0.0);
        }
        let max = beta * self.max_deviation;
        if n > max {
            let s = if n > 0.0 { max / n } else { 0.0 };
            (u_t_w * s, s)
        } else {
            (*u_t_w, 1.0)
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::testutil::Lcg;

    /// The scalar plant of eqs. (23), (28): `F_dot = -c x_dot_p`, the path pushing the contact
    /// point into the obstacle at `v` (< 0), no nullspace authority. The excess over the limit
    /// decays as `e^(-t / T_r)` once the task space acts (closed form), and the force then stays
    /// at the limit.
    #[test]
    fn the_excess_force_decays_with_t_r_and_the_force_holds_at_the_limit() {
        let r = Relaxation {
            force_limit: 3.0,
            time_constant: 0.2,
            onset: 1.0,
            max_deviation: 1.0,
        };
        let (c, v, dt) = (60.0, -0.05, 1e-5);
        let f0 = 9.0;
        let mut f = f0;
        let mut t = 0.0;
        let mut worst: f64 = 0.0;
        while t < 3.0 {
            let r_t = r.demand(f, c, v);
            let x_dot = v - r_t; // k_t u_t = r_t
            f += -c * x_dot * dt;
            t += dt;
            let exact = r.force_limit + (f0 - r.force_limit) * (-t / r.time_constant).exp();
            worst = worst.max((f - exact).abs());
        }
        assert!(
            worst < 1e-3,
            "largest deviation from the exponential {worst} N"
        );
        assert!((f - 3.0).abs() < 1e-3, "held at the limit: {f}");
    }

    #[test]
    fn it_never_pushes_and_does_nothing_while_the_rest_relieves_fast_enough() {
        let r = Relaxation::default();
        let mut rng = Lcg::new(7);
        for _ in 0..1000 {
            let f = rng.uniform(0.0, 20.0);
            let x = rng.uniform(-1.0, 1.0);
            assert!(r.demand(f, 60.0, x) <= 0.0);
        }
        // moving away faster than the target dynamics ask: nothing to do
        let need = (8.0 - r.force_limit) / (60.0 * r.time_constant);
        assert_eq!(r.demand(8.0, 60.0, need + 1e-6), 0.0);
        assert!(r.demand(8.0, 60.0, need - 1e-3) < 0.0);
        // no contact, no input; continuous at the contact's start and end
        assert_eq!(r.demand(0.0, 60.0, -1.0), 0.0);
        assert!(r.demand(1e-6, 60.0, -1.0).abs() < 1e-9);
        assert_eq!(r.demand(f64::NAN, 60.0, -1.0), 0.0);
        assert_eq!(r.demand(5.0, 60.0, f64::INFINITY), 0.0);
    }

    /// The ideal task-error dynamics `e_dot = -beta e + u` with arbitrary inputs scaled by
    /// `bound`: `|e|` never exceeds `d_max` (the module docs' argument), and an input within the
    /// bound is untouched.
    #[test]
    fn the_bounded_input_keeps_the_deviation_within_d_max() {
        let r = Relaxation {
            max_deviation: 0.05,
            ..Relaxation::default()
        };
        let beta = 10.0;
        let mut rng = Lcg::new(3);
        let mut e = Vector3::zeros();
        let mut largest: f64 = 0.0;
        let dt = 1e-4;
        let mut u = Vector3::zeros();
        for k in 0..200_000 {
            if k % 5000 == 0 {
                u = Vector3::new(
                    rng.uniform(-5.0, 5.0),
                    rng.uniform(-5.0, 5.0),
                    rng.uniform(-5.0, 5.0),
                );
            }
            let (b, s) = r.bound(&u, beta);
            assert!(b.norm() <= beta * r.max_deviation * (1.0 + 1e-12));
            assert!((b.normalize() - u.normalize()).norm() < 1e-12 && s <= 1.0);
            // exact step of the linear ODE for a constant input
            let a = (-beta * dt).exp();
            e = e * a + b * ((1.0 - a) / beta);
            largest = largest.max(e.norm());
        }
        assert!(largest <= r.max_deviation * (1.0 + 1e-9), "{largest}");
        assert!(
            largest > 0.9 * r.max_deviation,
            "the bound is reached: {largest}"
        );
        let small = Vector3::new(0.1, 0.0, 0.0);
        assert_eq!(r.bound(&small, beta), (small, 1.0));
        assert_eq!(
            r.bound(&Vector3::new(f64::NAN, 0.0, 0.0), beta).0,
            Vector3::zeros()
        );
    }
}
