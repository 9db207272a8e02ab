//! touchplan-planner: the motion planner of section IV of Schuetz et al. as a library.
//!
//! placeholder (being written)

pub mod extensions;
pub mod feedback;
pub mod framework;
pub mod rmrc;
mod types;

pub use types::{
    JointMatrix, JointVector, MAX_CONTACTS, MAX_JOINTS, PositionJacobian, PseudoInverse,
    active_mask,
};

#[cfg(test)]
mod testutil;
