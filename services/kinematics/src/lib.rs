//! touchplan-kinematics: the robot model of a serial chain, loaded once from URDF, and its
//! forward kinematics and position Jacobians on fixed-size nalgebra types for the 1 kHz loop.
//!
//! One job: given a joint vector `q`, where is every link, and how does a point on a link move
//! with `q` (`J_w` of eq. (8) at the end effector, `J_p` of eqs. (13), (17) at the contact point).
//!
//! - [`Chain::from_urdf_file`] walks a URDF tree from a base link to a tip link (prismatic,
//!   revolute, continuous and fixed joints; fixed joints are folded into the moving frames).
//! - [`Chain::forward`] returns [`LinkFrames`] (world = base link frame), a `Copy` value;
//!   [`Chain::forward_into`] updates one kept by the control loop (cheapest).
//! - [`LinkFrames::point`] / [`LinkFrames::jacobian`] for any frame from [`Chain::link`].
//! - [`tree::FrameTree`]: the same frames as the URDF's parent -> child transforms (`/tf` of the
//!   recorder and the live view).
//!
//! The hot path allocates nothing (an integration test proves it with a counting allocator).
//!
//! ```
//! use std::path::Path;
//! use nalgebra::Vector3;
//! use touchplan_kinematics::{Chain, JointVector};
//!
//! let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/robot/crops9.urdf");
//! let chain = Chain::from_urdf_file(&urdf, "base_link", "tool0").unwrap();
//! assert_eq!(chain.dof(), 9);
//! let contact = chain.link("tactile_link4").unwrap(); // centre of link 4, r_p of the paper
//! assert_eq!(contact.index, 4);
//! let frames = chain.forward(&chain.mid_configuration());
//! let j_w = frames.jacobian(&chain.tip(), &Vector3::zeros());   // 3 x 16, columns >= 9 zero
//! let j_p = frames.jacobian(&contact, &Vector3::zeros());       // columns >= 4 zero
//! assert_eq!(j_p.column(5).norm(), 0.0);
//! # let _ = j_w;
//! ```
#![forbid(unsafe_code)]

mod chain;
mod error;
mod frames;
pub mod geometry;
mod joint;
mod load;
pub mod tree;

pub use chain::Chain;
pub use error::ModelError;
pub use frames::{LinkFrames, LinkRef};
pub use joint::{Joint, JointKind};

/// Project-wide joint capacity: joint arrays are this long plus a count.
pub const MAX_JOINTS: usize = 16;

/// A joint vector of capacity [`MAX_JOINTS`]; entries beyond the chain's `dof` are ignored.
pub type JointVector = nalgebra::SVector<f64, MAX_JOINTS>;

/// Position Jacobian `d p / d q`, 3 x [`MAX_JOINTS`]; columns `>= dof` are zero.
pub type PositionJacobian = nalgebra::SMatrix<f64, 3, MAX_JOINTS>;

#[cfg(test)]
mod tests {
    fn send_sync<T: Send + Sync + 'static>() {}

    #[test]
    fn public_types_are_send_and_sync() {
        send_sync::<crate::Chain>();
        send_sync::<crate::LinkFrames>();
        send_sync::<crate::ModelError>();
    }
}
