//! The gradient-based approach, eqs. (10)-(14): the elastic potential of the environment
//! added to the secondary cost.
//!
//! ```text
//! H_new = H + eps_e H_e                                   (10)
//! Delta r_p = r_p - r_p,0                                 (11)
//! H_e = 1/2 c Delta r_p^T Delta r_p                       (12)
//! dH_e/dq = c Delta r_p^T J_p = -F_p^T J_p                (13)   (F_p = -c Delta r_p)
//! dH_new/dq^T = dH/dq^T - eps_e J_p^T F_p                 (14)
//! ```
//!
//! Used in eq. (8), `-alpha N_w dH_new/dq^T` moves the contact point along `+F_p` (away from
//! the obstacle) inside the nullspace: a first-order decay of the force with rate
//! `alpha eps_e c k_n` (`k_n` of eq. (25)). The measured `F_p` stands in for `-c Delta r_p`, so
//! neither `c` nor the unstressed position `r_p,0` has to be known. With several contacts the
//! potentials add (section IV-F): call [`add_elastic_gradient`] once per contact.
//!
//! ```
//! use touchplan_planner::gradient::add_elastic_gradient;
//! use touchplan_planner::{JointVector, PositionJacobian};
//! use nalgebra::Vector3;
//! let mut j_p = PositionJacobian::zeros();
//! j_p[(0, 0)] = 1.0;
//! let mut grad = JointVector::zeros();
//! add_elastic_gradient(&mut grad, &j_p, &Vector3::new(4.0, 0.0, 0.0), 1.0);
//! assert_eq!(grad[0], -4.0); // descending the gradient moves joint 0 along +F_p
//! ```

use nalgebra::Vector3;

use crate::types::{JointVector, PositionJacobian};

/// The elastic potential `H_e = 1/2 c |Delta r_p|^2` of eq. (12), with the displacement
/// `Delta r_p = r_p - r_p,0` of eq. (11).
pub fn elastic_potential(c: f64, r_p: &Vector3<f64>, r_p0: &Vector3<f64>) -> f64 {
    0.5 * c * (r_p - r_p0).norm_squared()
}

/// Adds `-eps_e J_p^T F_p` (eqs. (13), (14)) to the cost gradient `grad` (`dH/dq^T`): the
/// gradient of the extended cost `H_new = H + eps_e H_e`, eq. (10).
pub fn add_elastic_gradient(
    grad: &mut JointVector,
    j_p: &PositionJacobian,
    f_p: &Vector3<f64>,
    eps_e: f64,
) {
    *grad -= j_p.transpose() * (f_p * eps_e);
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::testutil::{Lcg, random_jacobian};

    #[test]
    fn elastic_gradient_matches_finite_differences_of_the_potential() {
        // linear contact kinematics r_p(q) = r0 + J_p q: eq. (13) is exact
        let mut rng = Lcg::new(9);
        let j_p = random_jacobian(&mut rng, 9);
        let r0 = Vector3::new(0.1, 0.2, 0.3);
        let r_p0 = Vector3::new(0.0, 0.25, 0.2);
        let c = 60.0;
        let q = JointVector::from_fn(|i, _| if i < 9 { rng.uniform(-0.5, 0.5) } else { 0.0 });
        let r = |q: &JointVector| r0 + j_p * q;
        let f_p = -(r(&q) - r_p0) * c;
        let mut grad = JointVector::zeros();
        add_elastic_gradient(&mut grad, &j_p, &f_p, 1.0);
        for i in 0..9 {
            let h = 1e-6;
            let mut qp = q;
            qp[i] += h;
            let mut qm = q;
            qm[i] -= h;
            let fd = (elastic_potential(c, &r(&qp), &r_p0) - elastic_potential(c, &r(&qm), &r_p0))
                / (2.0 * h);
            assert!(
                (fd - grad[i]).abs() < 1e-6,
                "joint {i}: {fd} vs {}",
                grad[i]
            );
        }
    }
}
