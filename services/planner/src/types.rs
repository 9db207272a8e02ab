//! Fixed-capacity matrix types shared by every module.
//!
//! All joint-space quantities have the project-wide capacity [`MAX_JOINTS`]; a chain with
//! `dof < MAX_JOINTS` uses the first `dof` entries and keeps the rest exactly zero
//! (zero Jacobian columns, zero inverse weights), so inactive joints never affect a result.

use nalgebra::SMatrix;

pub use touchplan_kinematics::{JointVector, MAX_JOINTS, PositionJacobian};

/// A [`MAX_JOINTS`] x 3 matrix, e.g. the weighted pseudoinverse `J_w#` of eq. (8).
pub type PseudoInverse = SMatrix<f64, MAX_JOINTS, 3>;

/// A [`MAX_JOINTS`] x [`MAX_JOINTS`] matrix, e.g. the nullspace projector `N_w` of eq. (8).
pub type JointMatrix = SMatrix<f64, MAX_JOINTS, MAX_JOINTS>;

/// Maximum number of contact controller instances (one per contact link, section IV-F).
pub const MAX_CONTACTS: usize = 4;

/// A mask with ones in the first `dof` entries and zeros elsewhere.
pub fn active_mask(dof: usize) -> JointVector {
    JointVector::from_fn(|i, _| if i < dof { 1.0 } else { 0.0 })
}
