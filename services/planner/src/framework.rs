//! The general control framework: system inputs in task space, joint space and nullspace,
//! eqs. (15)-(29).
//!
//! Eq. (15) extends the resolved rate equation by three inputs:
//!
//! ```text
//! q_dot = J_w# (w_dot_d,eff - u_t,w) - u_j,q - N_w (u_n,q + alpha dH/dq^T)          (15)
//! u_n,q = J_p^T u_n   (18)     u_j,q = J_p^T u_j   (19)     u_t,w = J_w J_p^T u_t   (20)
//! u_{j,n,t} = F_hat_p u_{j,n,t}  (22),   F_hat_p = F_p / |F_p|  (16)
//! ```
//!
//! Projected on the contact direction this gives the scalar contact-space equation
//!
//! ```text
//! x_dot_p = x_dot_p,d,eff - k_t u_t - k_j u_j - k_n u_n                                (23)
//! x_dot_p,d,eff = F_hat^T J_p J_w# w_dot_d,eff                                         (24)
//! k_n = F_hat^T J_p N_w J_p^T F_hat   (25)   k_t = F_hat^T J_p J_w# J_w J_p^T F_hat   (26)
//! k_j = F_hat^T J_p J_p^T F_hat       (27)
//! ```
//!
//! and with a linear elastic, frictionless contact `dF_p = -c dx_p` (28) the force dynamics
//!
//! ```text
//! F_dot_p = -c x_dot_p,d,eff + c k_t u_t + c k_j u_j + c k_n u_n                      (29)
//! ```
//!
//! # Sign convention
//!
//! `F_p` is the force the obstacle exerts on the robot's cover, so `F_hat_p` points *from the
//! obstacle into the cover*. `x_p` is the contact point's coordinate along `F_hat_p`:
//! `x_dot_p > 0` moves the contact point away from the obstacle (the force decreases, hence
//! the minus in (28)), `x_dot_p < 0` pushes into it. Positive `u` moves the contact point
//! *into* the obstacle (the inputs enter (15) with a minus); the feedback controllers of
//! [`crate::feedback`] therefore command negative `u` to relieve a force.

use nalgebra::Vector3;

use crate::rmrc::Resolved;
use crate::types::{JointVector, PositionJacobian};

/// The joint-space representation of the three system inputs of eq. (15) and the gradient.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SystemInputs {
    /// `u_t,w`, task-space input (3-D, end-effector space).
    pub u_t_w: Vector3<f64>,
    /// `u_j,q`, joint-space input.
    pub u_j_q: JointVector,
    /// `u_n,q`, nullspace input (before projection).
    pub u_n_q: JointVector,
    /// `alpha dH/dq^T`, the (already scaled) secondary-cost gradient.
    pub alpha_grad_h: JointVector,
}

impl Default for SystemInputs {
    fn default() -> Self {
        Self {
            u_t_w: Vector3::zeros(),
            u_j_q: JointVector::zeros(),
            u_n_q: JointVector::zeros(),
            alpha_grad_h: JointVector::zeros(),
        }
    }
}

/// Eq. (15): `q_dot = J_w# (w_dot_d,eff - u_t,w) - u_j,q - N_w (u_n,q + alpha dH/dq^T)`.
///
/// With all inputs zero this is the RMRC of eq. (8).
pub fn joint_velocity(
    resolved: &Resolved,
    w_dot_d_eff: &Vector3<f64>,
    inputs: &SystemInputs,
) -> JointVector {
    resolved.apply_pinv(&(w_dot_d_eff - inputs.u_t_w))
        - inputs.u_j_q
        - resolved.project(&(inputs.u_n_q + inputs.alpha_grad_h))
}

/// Everything eqs. (18)-(27) need about one contact, for one cycle.
///
/// Built from the contact Jacobian `J_p`, the unit contact direction `F_hat_p` and the
/// resolved task velocity; the vectors are kept so that the scalar controller outputs can be
/// mapped back to joint space without further matrix products.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactProjection {
    /// `F_hat_p` (unit, world frame).
    pub direction: Vector3<f64>,
    /// `g = J_p^T F_hat_p`: a scalar input `u` becomes `u_n,q = u_j,q = g u` (eq. (18),
    /// eq. (19), with eq. (22)).
    pub g: JointVector,
    /// `J_w g`: a scalar input `u` becomes `u_t,w = (J_w g) u` (eq. (20)).
    pub jw_g: Vector3<f64>,
    /// `N_w g`: the joint velocity of a unit nullspace input is `-N_w g`.
    pub n_g: JointVector,
    /// `J_w# J_w g`: the joint velocity of a unit task-space input is `-J_w# J_w g`.
    pub t_g: JointVector,
    /// `x_dot_p,d,eff`, eq. (24).
    pub x_dot_d_eff: f64,
    /// `k_n`, eq. (25) (>= 0).
    pub k_n: f64,
    /// `k_t`, eq. (26) (>= 0 for `W = I`; for other weights it can have either sign).
    pub k_t: f64,
    /// `k_j`, eq. (27) (>= 0).
    pub k_j: f64,
}

impl ContactProjection {
    /// Projects eq. (15) on the contact direction: the contact-point motion of eq. (21)
    /// (`r_dot_p = J_p q_dot`, eq. (17), with `q_dot` of eq. (15) and the inputs of eqs. (18)-(20))
    /// multiplied by `F_hat_p^T` (eq. (16)) gives the scalar eq. (23) with the terms of eqs.
    /// (24)-(27).
    ///
    /// `q_dot_task = J_w# w_dot_d,eff` is the task part of the joint velocity (computed once per
    /// cycle for all contacts); `direction` must be a unit vector.
    pub fn new(
        resolved: &Resolved,
        j_w: &PositionJacobian,
        j_p: &PositionJacobian,
        direction: &Vector3<f64>,
        q_dot_task: &JointVector,
    ) -> Self {
        Self::from_g(
            resolved,
            j_w,
            &(j_p.transpose() * direction),
            direction,
            q_dot_task,
        )
    }

    /// [`Self::new`] from `g = J_p^T F_hat_p` (e.g. from
    /// `LinkFrames::point_jacobian_transpose_mul`, which does not form `J_p`).
    #[inline]
    pub fn from_g(
        resolved: &Resolved,
        j_w: &PositionJacobian,
        g: &JointVector,
        direction: &Vector3<f64>,
        q_dot_task: &JointVector,
    ) -> Self {
        let g = *g;
        let jw_g: Vector3<f64> = j_w * g;
        let n_g = resolved.project(&g);
        let t_g = resolved.apply_pinv(&jw_g);
        Self {
            direction: *direction,
            g,
            jw_g,
            n_g,
            t_g,
            x_dot_d_eff: g.dot(q_dot_task),
            // N_w is symmetric PSD (see crate::rmrc): clamp the round-off below zero
            k_n: g.dot(&n_g).max(0.0),
            // g^T W^-1 J^T A^-1 J g: not a symmetric form for W != I, may be negative
            k_t: g.dot(&t_g),
            k_j: g.norm_squared(),
        }
    }

    /// The contact-space velocity `x_dot_p = F_hat^T J_p q_dot` of a joint velocity: the left
    /// side of eq. (23), i.e. eq. (21)'s `r_dot_p` along `F_hat_p`.
    pub fn contact_velocity(&self, q_dot: &JointVector) -> f64 {
        self.g.dot(q_dot)
    }
}

/// Eq. (29): the contact force rate for stiffness `c` and scalar inputs `u_t`, `u_j`, `u_n`.
pub fn force_rate(projection: &ContactProjection, c: f64, u_t: f64, u_j: f64, u_n: f64) -> f64 {
    -c * projection.x_dot_d_eff
        + c * projection.k_t * u_t
        + c * projection.k_j * u_j
        + c * projection.k_n * u_n
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::rmrc::Damping;
    use crate::testutil::{Lcg, random_jacobian, random_weights};

    const DOF: usize = 9;

    fn setup(
        seed: u64,
    ) -> (
        Resolved,
        PositionJacobian,
        PositionJacobian,
        Vector3<f64>,
        Vector3<f64>,
    ) {
        let mut rng = Lcg::new(seed);
        let j_w = random_jacobian(&mut rng, DOF);
        let j_p = random_jacobian(&mut rng, DOF);
        let w_inv = random_weights(&mut rng, DOF);
        let r = Resolved::new(&j_w, &w_inv, &Damping::default()).expect("regular");
        let dir = Vector3::new(
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
        )
        .normalize();
        let w_dot = Vector3::new(
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
        );
        (r, j_w, j_p, dir, w_dot)
    }

    #[test]
    fn nullspace_input_does_not_move_the_end_effector() {
        for seed in 0..20 {
            let (r, j_w, _, _, w_dot) = setup(seed);
            let mut rng = Lcg::new(100 + seed);
            let without = joint_velocity(&r, &w_dot, &SystemInputs::default());
            let inputs = SystemInputs {
                u_n_q: JointVector::from_fn(
                    |i, _| if i < DOF { rng.uniform(-5.0, 5.0) } else { 0.0 },
                ),
                alpha_grad_h: JointVector::from_fn(|i, _| {
                    if i < DOF { rng.uniform(-1.0, 1.0) } else { 0.0 }
                }),
                ..SystemInputs::default()
            };
            let with = joint_velocity(&r, &w_dot, &inputs);
            assert!((with - without).norm() > 1e-3, "the input does something");
            assert!((j_w * with - j_w * without).norm() < 1e-10);
            assert!((j_w * without - w_dot).norm() < 1e-10);
        }
    }

    #[test]
    fn contact_space_equation_23_matches_the_joint_velocity() {
        for seed in 0..20 {
            let (r, j_w, j_p, dir, w_dot) = setup(seed);
            let q_task = r.apply_pinv(&w_dot);
            let p = ContactProjection::new(&r, &j_w, &j_p, &dir, &q_task);
            let (u_t, u_j, u_n) = (0.3, -0.7, 1.1);
            // vector inputs through eqs. (18)-(20), (22)
            let inputs = SystemInputs {
                u_t_w: j_w * (j_p.transpose() * (dir * u_t)),
                u_j_q: j_p.transpose() * (dir * u_j),
                u_n_q: j_p.transpose() * (dir * u_n),
                alpha_grad_h: JointVector::zeros(),
            };
            let q_dot = joint_velocity(&r, &w_dot, &inputs);
            let lhs = dir.dot(&(j_p * q_dot));
            let rhs = p.x_dot_d_eff - p.k_t * u_t - p.k_j * u_j - p.k_n * u_n;
            assert!((lhs - rhs).abs() < 1e-10, "{lhs} vs {rhs}");
            assert!((p.contact_velocity(&q_dot) - lhs).abs() < 1e-12);
            // eq. (24)-(27) against their literal matrix products
            let n = r.nullspace();
            let pinv = r.pinv();
            let k_n = (dir.transpose() * j_p * n * j_p.transpose() * dir)[(0, 0)];
            let k_t = (dir.transpose() * j_p * pinv * j_w * j_p.transpose() * dir)[(0, 0)];
            let k_j = (dir.transpose() * j_p * j_p.transpose() * dir)[(0, 0)];
            let x = (dir.transpose() * j_p * pinv * w_dot)[(0, 0)];
            assert!((p.k_n - k_n).abs() < 1e-12 && (p.k_t - k_t).abs() < 1e-12);
            assert!((p.k_j - k_j).abs() < 1e-12 && (p.x_dot_d_eff - x).abs() < 1e-12);
            // eq. (29) with c: F_dot = -c x_dot_p
            let c = 60.0;
            assert!((force_rate(&p, c, u_t, u_j, u_n) + c * lhs).abs() < 1e-8);
        }
    }
}
