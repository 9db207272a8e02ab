//! Actuated joints of a chain.

use nalgebra::{Isometry3, Vector3};

/// How an actuated joint moves its child link.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Translation along the axis, `q` in metres.
    Prismatic,
    /// Rotation about the axis, `q` in radians (URDF `revolute` and `continuous`).
    Revolute,
}

/// One actuated joint, in chain order (index 0 is the joint nearest the base).
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// URDF joint name.
    pub name: String,
    /// Prismatic or revolute.
    pub kind: JointKind,
    /// Lower position limit (m or rad); `-inf` for a continuous joint.
    pub lower: f64,
    /// Upper position limit (m or rad); `+inf` for a continuous joint.
    pub upper: f64,
    /// Velocity limit (m/s or rad/s); `+inf` if a continuous joint gives none.
    pub max_velocity: f64,
    /// Unit axis in the joint frame (URDF `<axis>`, normalized).
    pub axis: Vector3<f64>,
    /// The joint frame relative to the parent link frame (URDF `<origin>`).
    pub origin: Isometry3<f64>,
    /// URDF parent link.
    pub parent: String,
    /// URDF child link (the link this joint moves).
    pub child: String,
}

impl Joint {
    /// True if the joint has finite position limits (false for continuous joints).
    pub fn is_bounded(&self) -> bool {
        self.lower.is_finite() && self.upper.is_finite()
    }
}
