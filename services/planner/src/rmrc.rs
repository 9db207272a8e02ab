//! Resolved Motion Rate Control with a weighted, damped pseudoinverse: eq. (8).
//!
//! ```text
//! q_dot     = J_w# w_dot_d,eff + alpha N_w (-dH/dq)^T
//! J_w#      = W^-1 J^T (J W^-1 J^T)^-1
//! N_w       = "W^-1 (I - J_w# J)"            (paper; see below for the order used here)
//! w_dot_d,eff = w_dot_d + beta (w_d - w)      (drift compensation)
//! ```
//!
//! # The weighting `W`
//!
//! `W` is diagonal with one positive weight per active joint: a large weight makes a joint
//! "expensive", the pseudoinverse then solves `min q_dot^T W q_dot  s.t.  J q_dot = w_dot`.
//! Inactive joints (index `>= dof`) get `W^-1 = 0`, so their rows of `J_w#` and their rows and
//! columns of `N_w` are exactly zero.
//!
//! # What the `W^-1` in `N_w` means
//!
//! The nullspace term acts on a *gradient* `dH/dq^T`, a covector. `W^-1` converts it into a
//! joint velocity in the metric `W` (the steepest-descent direction of `H` for the norm
//! `q_dot^T W q_dot`), and `(I - J_w# J)` is the `W`-orthogonal projector onto the nullspace of
//! `J`. Read literally, the paper's `W^-1 (I - J_w# J)` applies the projector *first* and the
//! metric after: for `W != I` that product does not annihilate `J` (the secondary motion would
//! then move the end effector). We therefore implement
//!
//! ```text
//! N_w = (I - J_w# J) W^-1 = W^-1 - W^-1 J^T (J W^-1 J^T)^-1 J W^-1 = W^-1 (I - J_w# J)^T
//! ```
//!
//! which equals the paper's expression for `W = I`, keeps the paper's `W^-1` factor, satisfies
//! `J N_w = 0` for every `W`, and is symmetric positive semi-definite. The latter makes the
//! contact-space gain `k_n = F^T J_p N_w J_p^T F` of eq. (25) non-negative, which the feedback
//! controllers rely on.
//!
//! # Damping near singularities
//!
//! We use damped least squares (Nakamura/Hanafusa, Wampler) with the damping switched in
//! smoothly below a threshold `epsilon` on the smallest singular value `sigma_min` of the
//! weighted Jacobian `J W^-1/2` (Maciejewski & Klein, Chiaverini):
//!
//! ```text
//! lambda^2 = lambda_max^2 (1 - (sigma_min / epsilon)^2)   if sigma_min < epsilon, else 0
//! J_w#     = W^-1 J^T (J W^-1 J^T + lambda^2 I)^-1
//! ```
//!
//! Why `sigma_min` and not the manipulability `sqrt(det(J W^-1 J^T))`: the product of the three
//! singular values can be small while no direction is singular (a uniformly short reach), and it
//! mixes units; `sigma_min` measures exactly the direction in which the inverse blows up.
//! Away from singularities (`sigma_min >= epsilon`) the solution is the exact pseudoinverse
//! (`J J_w# = I`, `J N_w = 0`); below, `|J_w#| <= 1 / (2 lambda)` stays bounded at the price of a
//! task-space error in the singular direction and a small leak `J N_w != 0` of the nullspace
//! motion into task space. `sigma_min^2` is the smallest eigenvalue of the 3 x 3 matrix
//! `J W^-1 J^T` (closed-form symmetric eigenvalues, evaluated only when a cheap
//! positive-definiteness test of `J W^-1 J^T - epsilon^2 I` says damping may be due); the
//! 3 x 3 inverse is explicit on fixed-size types (adjugate of the symmetric positive definite
//! matrix, refused when it is not positive definite).
//!
//! # Cost: the chain's own dof
//!
//! Joint vectors have the capacity `MAX_JOINTS` = 16; a 9-DOF chain uses 9 entries. [`Resolved`]
//! keeps `J W^-1` (3 x n) and the 3 x 3 inverse `A^-1 = (J W^-1 J^T + lambda^2 I)^-1` and never
//! forms `J_w#` (n x 3) or `N_w` (n x n): `J_w# v = (J W^-1)^T (A^-1 v)` and
//! `N_w g = W^-1 g - (J W^-1)^T (A^-1 (J W^-1 g))` are thin products over the first
//! [`Resolved::width`] columns only (exact: `W^-1` is zero beyond). The results agree with the
//! explicit 16-wide products to rounding (`tests::thin_products_match_the_explicit_16_wide_matrices`).
//!
//! # Example
//!
//! ```
//! use touchplan_planner::rmrc::{Damping, Resolved};
//! use touchplan_planner::{JointVector, PositionJacobian};
//! use nalgebra::Vector3;
//!
//! let mut j = PositionJacobian::zeros();
//! j[(0, 0)] = 1.0; j[(1, 1)] = 1.0; j[(2, 2)] = 1.0; j[(0, 3)] = 0.5;
//! let mut w_inv = JointVector::zeros();
//! for i in 0..4 { w_inv[i] = 1.0; }
//! let r = Resolved::new(&j, &w_inv, &Damping::default()).expect("regular");
//! let q_dot = r.apply_pinv(&Vector3::new(0.1, 0.0, 0.0));
//! assert!((j * q_dot - Vector3::new(0.1, 0.0, 0.0)).norm() < 1e-12);
//! // a nullspace motion does not move the end effector
//! let n = r.project(&JointVector::from_element(1.0));
//! assert!((j * n).norm() < 1e-12);
//! ```

use nalgebra::{Matrix3, Vector3};

use crate::types::{JointMatrix, JointVector, MAX_JOINTS, PositionJacobian, PseudoInverse};

/// Damped-least-squares settings for [`Resolved`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Damping {
    /// Threshold `epsilon` on the smallest singular value of `J W^-1/2` below which damping
    /// is switched in. `0` disables damping.
    pub threshold: f64,
    /// Damping `lambda_max` reached at `sigma_min = 0`.
    pub lambda_max: f64,
}

impl Default for Damping {
    fn default() -> Self {
        Self {
            threshold: 0.04,
            lambda_max: 0.04,
        }
    }
}

impl Damping {
    /// The damping `lambda^2` for a smallest singular value `sigma_min`.
    pub fn lambda_sq(&self, sigma_min: f64) -> f64 {
        if self.threshold <= 0.0 || sigma_min >= self.threshold {
            0.0
        } else {
            let x = sigma_min / self.threshold;
            self.lambda_max * self.lambda_max * (1.0 - x * x)
        }
    }
}

/// Why a pseudoinverse could not be formed.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum RmrcError {
    /// `J W^-1 J^T + lambda^2 I` is not positive definite: the Jacobian is singular and damping
    /// is off (or zero), or an input is not finite.
    #[error("singular Jacobian (sigma_min = {sigma_min:e}) and no damping to regularise it")]
    Singular {
        /// The smallest singular value found.
        sigma_min: f64,
    },
}

/// The resolved-rate solution of eq. (8) for one Jacobian: `J_w#` and the means to apply
/// `N_w`, computed once per cycle and then applied to any number of vectors.
#[derive(Clone, Copy, Debug)]
pub struct Resolved {
    /// Columns `>= n` have `W^-1 = 0` (inactive joints): the chain's own dof in the planner.
    /// Every product below runs over the first `n` columns only, which is exact (the rest
    /// of `J W^-1` and the rows of `J_w#` beyond are zero).
    n: usize,
    w_inv: JointVector,
    /// `J W^-1` (3 x n).
    j_winv: PositionJacobian,
    /// `(J W^-1 J^T + lambda^2 I)^-1`: `J_w# = (J W^-1)^T` times this, applied as two thin
    /// products (`3 x 3`, then `n x 3`) instead of forming the `n x 3` matrix.
    a_inv: Matrix3<f64>,
    /// `J W^-1 J^T` (undamped).
    a: Matrix3<f64>,
    lambda_sq: f64,
}

impl Resolved {
    /// Computes `J_w# = W^-1 J^T (J W^-1 J^T + lambda^2 I)^-1` (eq. (8)).
    ///
    /// `w_inv` is the diagonal of `W^-1`: positive for active joints, zero for inactive ones.
    /// The smallest singular value is only computed (closed-form 3 x 3 eigenvalue) when the
    /// cheap test "`J W^-1 J^T - epsilon^2 I` is positive definite" fails, i.e. when damping may
    /// be needed; the 3 x 3 inverse is explicit (adjugate of the symmetric positive definite
    /// matrix).
    #[inline]
    pub fn new(
        jacobian: &PositionJacobian,
        w_inv: &JointVector,
        damping: &Damping,
    ) -> Result<Self, RmrcError> {
        // columns with W^-1 = 0 (inactive joints) contribute nothing: stop after the last active
        let n = (0..MAX_JOINTS)
            .rev()
            .find(|&c| w_inv[c] != 0.0)
            .map_or(0, |c| c + 1);
        let mut j_winv = PositionJacobian::zeros();
        let (mut a00, mut a01, mut a02, mut a11, mut a12, mut a22) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for c in 0..n {
            let w = w_inv[c];
            let (jx, jy, jz) = (jacobian[(0, c)], jacobian[(1, c)], jacobian[(2, c)]);
            let (x, y, z) = (jx * w, jy * w, jz * w);
            j_winv[(0, c)] = x;
            j_winv[(1, c)] = y;
            j_winv[(2, c)] = z;
            a00 += x * jx;
            a01 += x * jy;
            a02 += x * jz;
            a11 += y * jy;
            a12 += y * jz;
            a22 += z * jz;
        }
        let a = Matrix3::new(a00, a01, a02, a01, a11, a12, a02, a12, a22);
        let eps2 = damping.threshold * damping.threshold;
        let lambda_sq = if damping.threshold > 0.0
            && !is_positive_definite(&(a - Matrix3::from_diagonal_element(eps2)))
        {
            damping.lambda_sq(sym3_min_eigenvalue(&a).max(0.0).sqrt())
        } else {
            0.0
        };
        let damped = a + Matrix3::from_diagonal_element(lambda_sq);
        // ok_or_else: the eigenvalue only on the error path (it cost ~60 ns per cycle as ok_or)
        let a_inv = spd3_inverse(&damped).ok_or_else(|| RmrcError::Singular {
            sigma_min: sym3_min_eigenvalue(&a).max(0.0).sqrt(),
        })?;
        // a non-finite J makes `a` non-finite, which spd3_inverse refuses: J_w# is finite here
        Ok(Self {
            n,
            w_inv: *w_inv,
            j_winv,
            a_inv,
            a,
            lambda_sq,
        })
    }

    /// The weighted (damped) pseudoinverse `J_w# = W^-1 J^T (J W^-1 J^T + lambda^2 I)^-1`
    /// (formed on demand; [`Self::apply_pinv`] is cheaper per vector).
    pub fn pinv(&self) -> PseudoInverse {
        let mut pinv = PseudoInverse::zeros();
        for c in 0..self.n {
            let col = self.j_winv.column(c);
            for k in 0..3 {
                pinv[(c, k)] = col.dot(&self.a_inv.column(k));
            }
        }
        pinv
    }

    /// The diagonal of `W^-1`.
    pub fn w_inv(&self) -> &JointVector {
        &self.w_inv
    }

    /// The number of leading columns in use: entries of joint vectors at and beyond it are
    /// zero in every result (the chain's dof when all its joints are active).
    pub fn width(&self) -> usize {
        self.n
    }

    /// `J_w# v = (J W^-1)^T ((J W^-1 J^T + lambda^2 I)^-1 v)`.
    #[inline]
    pub fn apply_pinv(&self, v: &Vector3<f64>) -> JointVector {
        self.back(&(self.a_inv * v))
    }

    /// `(J W^-1)^T u`, over the columns in use.
    #[inline]
    fn back(&self, u: &Vector3<f64>) -> JointVector {
        let mut out = JointVector::zeros();
        for c in 0..self.n {
            out[c] =
                self.j_winv[(0, c)] * u.x + self.j_winv[(1, c)] * u.y + self.j_winv[(2, c)] * u.z;
        }
        out
    }

    /// `J W^-1 g` (3-D), over the columns in use.
    #[inline]
    fn j_winv_times(&self, g: &JointVector) -> Vector3<f64> {
        let (mut x, mut y, mut z) = (0.0, 0.0, 0.0);
        for c in 0..self.n {
            x += self.j_winv[(0, c)] * g[c];
            y += self.j_winv[(1, c)] * g[c];
            z += self.j_winv[(2, c)] * g[c];
        }
        Vector3::new(x, y, z)
    }

    /// `N_w g = W^-1 g - J_w# (J W^-1 g)`, the nullspace projection of a joint-space covector
    /// (eq. (8), see the module docs for the factor order). Entries of `g` at and beyond
    /// [`width`](Self::width) (inactive joints) are ignored; those of the result are zero.
    #[inline]
    pub fn project(&self, g: &JointVector) -> JointVector {
        let u = self.a_inv * self.j_winv_times(g);
        let mut out = JointVector::zeros();
        for c in 0..self.n {
            let back =
                self.j_winv[(0, c)] * u.x + self.j_winv[(1, c)] * u.y + self.j_winv[(2, c)] * u.z;
            out[c] = self.w_inv[c] * g[c] - back;
        }
        out
    }

    /// The explicit `N_w = (I - J_w# J) W^-1` (for tests and diagnostics; [`Self::project`] is
    /// cheaper per vector).
    pub fn nullspace(&self) -> JointMatrix {
        JointMatrix::from_diagonal(&self.w_inv) - self.pinv() * self.j_winv
    }

    /// The paper's literal `W^-1 (I - J_w# J)` for the Jacobian `jacobian` this solution was
    /// formed for (for the test that shows why it is not used: it does not annihilate `J` for
    /// `W != I`).
    pub fn nullspace_literal(&self, jacobian: &PositionJacobian) -> JointMatrix {
        let inner = JointMatrix::identity() - self.pinv() * jacobian;
        JointMatrix::from_diagonal(&self.w_inv) * inner
    }

    /// The smallest singular value of `J W^-1/2` (computed on demand).
    pub fn sigma_min(&self) -> f64 {
        sym3_min_eigenvalue(&self.a).max(0.0).sqrt()
    }

    /// The manipulability `sqrt(det(J W^-1 J^T))` (cheap).
    pub fn manipulability(&self) -> f64 {
        self.a.determinant().max(0.0).sqrt()
    }

    /// The damping `lambda^2` in effect (0 away from singularities).
    pub fn lambda_sq(&self) -> f64 {
        self.lambda_sq
    }
}

/// Sylvester's criterion for a symmetric 3 x 3 matrix.
fn is_positive_definite(a: &Matrix3<f64>) -> bool {
    let m2 = a[(0, 0)] * a[(1, 1)] - a[(0, 1)] * a[(0, 1)];
    a[(0, 0)] > 0.0 && m2 > 0.0 && a.determinant() > 0.0
}

/// Inverse of a symmetric positive definite 3 x 3 matrix by its adjugate; `None` if it is not
/// positive definite (or not finite).
fn spd3_inverse(a: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let (a00, a01, a02) = (a[(0, 0)], a[(0, 1)], a[(0, 2)]);
    let (a11, a12, a22) = (a[(1, 1)], a[(1, 2)], a[(2, 2)]);
    let c00 = a11 * a22 - a12 * a12;
    let c01 = a02 * a12 - a01 * a22;
    let c02 = a01 * a12 - a02 * a11;
    let c11 = a00 * a22 - a02 * a02;
    let c12 = a01 * a02 - a00 * a12;
    let c22 = a00 * a11 - a01 * a01;
    let det = a00 * c00 + a01 * c01 + a02 * c02;
    if !(det > 0.0 && det.is_finite() && a00 > 0.0 && c22 > 0.0) {
        return None;
    }
    let s = 1.0 / det;
    Some(Matrix3::new(c00, c01, c02, c01, c11, c12, c02, c12, c22) * s)
}

/// The drift-compensated task velocity `w_dot_d,eff = w_dot_d + beta (w_d - w)` of eq. (8).
pub fn drift_compensated(
    w_dot_d: &Vector3<f64>,
    w_d: &Vector3<f64>,
    w: &Vector3<f64>,
    beta: f64,
) -> Vector3<f64> {
    w_dot_d + (w_d - w) * beta
}

/// The smallest eigenvalue of a symmetric 3 x 3 matrix (closed form, Smith 1961).
pub fn sym3_min_eigenvalue(a: &Matrix3<f64>) -> f64 {
    let p1 = a[(0, 1)] * a[(0, 1)] + a[(0, 2)] * a[(0, 2)] + a[(1, 2)] * a[(1, 2)];
    let q = a.trace() / 3.0;
    let d0 = a[(0, 0)] - q;
    let d1 = a[(1, 1)] - q;
    let d2 = a[(2, 2)] - q;
    let p2 = d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * p1;
    let scale = q.abs().max(f64::MIN_POSITIVE);
    if p2 <= (1e-30 * scale) * scale {
        // a multiple of the identity
        return q;
    }
    let p = (p2 / 6.0).sqrt();
    let b = (a - Matrix3::from_diagonal_element(q)) / p;
    let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::testutil::{Lcg, random_jacobian, random_weights};

    const DOF: usize = 9;

    #[test]
    fn min_eigenvalue_matches_nalgebra() {
        let mut rng = Lcg::new(7);
        for _ in 0..200 {
            let m = Matrix3::from_fn(|_, _| rng.uniform(-1.0, 1.0));
            let a = m * m.transpose();
            let ours = sym3_min_eigenvalue(&a);
            let eig = a.symmetric_eigenvalues();
            let reference = eig.min();
            assert!((ours - reference).abs() < 1e-10, "{ours} vs {reference}");
        }
        assert_eq!(
            sym3_min_eigenvalue(&Matrix3::from_diagonal_element(2.5)),
            2.5
        );
    }

    #[test]
    fn pseudoinverse_is_right_inverse_and_nullspace_annihilates_j_for_w_not_identity() {
        let mut rng = Lcg::new(1);
        for _ in 0..50 {
            let j = random_jacobian(&mut rng, DOF);
            let w_inv = random_weights(&mut rng, DOF);
            let r = Resolved::new(&j, &w_inv, &Damping::default()).expect("regular");
            assert_eq!(r.lambda_sq(), 0.0, "random Jacobians are far from singular");
            let jj = j * r.pinv();
            assert!((jj - Matrix3::identity()).norm() < 1e-10);
            let n = r.nullspace();
            assert!((j * n).norm() < 1e-10, "J N_w = {}", (j * n).norm());
            // symmetric positive semi-definite
            assert!((n - n.transpose()).norm() < 1e-12);
            let g = JointVector::from_fn(|i, _| if i < DOF { rng.uniform(-1.0, 1.0) } else { 0.0 });
            assert!(g.dot(&(n * g)) >= -1e-12);
            // project() agrees with the explicit matrix
            assert!((r.project(&g) - n * g).norm() < 1e-12);
            // the paper's literal factor order leaks into task space for W != I
            assert!((j * r.nullspace_literal(&j)).norm() > 1e-6);
        }
    }

    /// The explicit formulation (16 x 3 `J_w#`, 16 x 16 `N_w` from nalgebra's own products and
    /// 3 x 3 inverse) against the thin products over the dof, damped and undamped.
    #[test]
    fn thin_products_match_the_explicit_16_wide_matrices() {
        let mut rng = Lcg::new(11);
        let mut damped = 0;
        for k in 0..400 {
            let dof = 3 + k % 14; // 3..=16
            let mut j = random_jacobian(&mut rng, dof);
            if k % 3 == 0 {
                // nearly singular: the third row almost a combination of the others
                let (a, b) = (rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0));
                let eps = rng.uniform(0.0, 0.05);
                for c in 0..dof {
                    j[(2, c)] = a * j[(0, c)] + b * j[(1, c)] + eps * rng.uniform(-1.0, 1.0);
                }
            }
            let w_inv = random_weights(&mut rng, dof);
            let d = Damping {
                threshold: 0.1,
                lambda_max: 0.1,
            };
            let r = Resolved::new(&j, &w_inv, &d).expect("damped");
            damped += usize::from(r.lambda_sq() > 0.0);
            let winv = JointMatrix::from_diagonal(&w_inv);
            let a = j * winv * j.transpose() + Matrix3::from_diagonal_element(r.lambda_sq());
            let pinv: PseudoInverse = winv * j.transpose() * a.try_inverse().unwrap();
            let n = winv - pinv * j * winv;
            let v = Vector3::new(
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
            );
            let g = JointVector::from_fn(|i, _| if i < dof { rng.uniform(-1.0, 1.0) } else { 0.0 });
            let close =
                |x: &JointVector, y: &JointVector| (x - y).amax() <= 1e-12 * y.amax().max(1.0);
            assert!(close(&r.apply_pinv(&v), &(pinv * v)), "case {k}: J_w# v");
            assert!(close(&r.project(&g), &(n * g)), "case {k}: N_w g");
            assert!((r.pinv() - pinv).amax() <= 1e-12 * pinv.amax().max(1.0));
            assert!((r.nullspace() - n).amax() <= 1e-12 * n.amax().max(1.0));
            assert_eq!(r.width(), dof);
        }
        assert!(damped > 50, "{damped} damped cases");
    }

    #[test]
    fn literal_and_implemented_nullspace_agree_for_identity_weights() {
        let mut rng = Lcg::new(3);
        let j = random_jacobian(&mut rng, DOF);
        let w_inv = crate::types::active_mask(DOF);
        let r = Resolved::new(&j, &w_inv, &Damping::default()).expect("regular");
        assert!((r.nullspace() - r.nullspace_literal(&j)).norm() < 1e-12);
    }

    #[test]
    fn inactive_joints_stay_exactly_zero() {
        let mut rng = Lcg::new(5);
        let j = random_jacobian(&mut rng, DOF);
        let w_inv = random_weights(&mut rng, DOF);
        let r = Resolved::new(&j, &w_inv, &Damping::default()).expect("regular");
        let n = r.nullspace();
        let g = JointVector::from_element(1.0);
        let p = r.project(&g);
        for i in DOF..crate::types::MAX_JOINTS {
            assert_eq!(r.pinv().row(i).norm(), 0.0);
            assert_eq!(n.row(i).norm(), 0.0);
            assert_eq!(n.column(i).norm(), 0.0);
            assert_eq!(p[i], 0.0);
        }
    }

    #[test]
    fn pseudoinverse_stays_bounded_through_a_singularity() {
        // Two columns span only x and y; the third direction vanishes with `s`.
        let w_inv = crate::types::active_mask(3);
        let damping = Damping {
            threshold: 0.05,
            lambda_max: 0.05,
        };
        // with lambda_max = epsilon, sigma / (sigma^2 + lambda^2) peaks at 1/epsilon on the band's edge
        let bound = 1.0 / 0.05 + 1e-9;
        let mut max_norm: f64 = 0.0;
        let mut prev: Option<PseudoInverse> = None;
        for k in 0..=2000 {
            let s = 0.1 - 1e-4 * k as f64; // 0.1 down to -0.1, through zero
            let mut j = PositionJacobian::zeros();
            j[(0, 0)] = 1.0;
            j[(1, 1)] = 1.0;
            j[(2, 2)] = s;
            let r = Resolved::new(&j, &w_inv, &damping).expect("damped");
            let pinv_z = r.pinv().column(2).norm();
            max_norm = max_norm.max(pinv_z);
            if s.abs() > 0.05 {
                assert!((j * r.pinv() - Matrix3::identity()).norm() < 1e-10);
            }
            // continuous: no jump between neighbouring samples
            if let Some(p) = prev {
                assert!((r.pinv() - p).norm() < 0.1, "jump at s = {s}");
            }
            prev = Some(r.pinv());
        }
        assert!(max_norm < bound, "max |J#| = {max_norm} (bound {bound})");
        assert!(max_norm > 5.0, "the damped band was crossed");
    }

    #[test]
    fn singular_without_damping_is_an_error_not_a_nan() {
        let mut j = PositionJacobian::zeros();
        j[(0, 0)] = 1.0;
        j[(1, 1)] = 1.0;
        let w_inv = crate::types::active_mask(3);
        let off = Damping {
            threshold: 0.0,
            lambda_max: 0.0,
        };
        assert!(matches!(
            Resolved::new(&j, &w_inv, &off),
            Err(RmrcError::Singular { .. })
        ));
        assert!(Resolved::new(&j, &w_inv, &Damping::default()).is_ok());
    }

    #[test]
    fn drift_compensation() {
        let v = drift_compensated(
            &Vector3::new(1.0, 0.0, 0.0),
            &Vector3::new(0.0, 1.0, 0.0),
            &Vector3::zeros(),
            10.0,
        );
        assert_eq!(v, Vector3::new(1.0, 10.0, 0.0));
    }
}
