//! Errors of model loading. The hot path (`forward`, `point`, `jacobian`) has none.

use thiserror::Error;

/// Why a robot model could not be loaded.
///
/// Every variant names the source (`file`: the URDF path, or `<string>` for
/// [`Chain::from_urdf_str`](crate::Chain::from_urdf_str)) and the element at fault.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The file could not be read or is not valid URDF XML.
    #[error("{file}: cannot parse URDF: {source}")]
    Parse {
        /// The URDF source.
        file: String,
        /// The parser's error.
        #[source]
        source: urdf_rs::UrdfError,
    },
    /// `base` or `tip` is not a link of the model.
    #[error("{file}: link `{link}` ({role}) is not in the model")]
    UnknownLink {
        /// The URDF source.
        file: String,
        /// The missing link.
        link: String,
        /// `"base"` or `"tip"`.
        role: &'static str,
    },
    /// The tip is not a descendant of the base.
    #[error("{file}: no kinematic path from base `{base}` to tip `{tip}` ({reason})")]
    NoPath {
        /// The URDF source.
        file: String,
        /// The requested base link.
        base: String,
        /// The requested tip link.
        tip: String,
        /// What stopped the walk.
        reason: String,
    },
    /// The path has more actuated joints than [`MAX_JOINTS`](crate::MAX_JOINTS).
    #[error(
        "{file}: path `{base}` -> `{tip}` has {count} actuated joints, at most {max} are supported"
    )]
    TooManyJoints {
        /// The URDF source.
        file: String,
        /// The requested base link.
        base: String,
        /// The requested tip link.
        tip: String,
        /// Actuated joints found on the path.
        count: usize,
        /// The capacity.
        max: usize,
    },
    /// The path has no actuated joint at all.
    #[error("{file}: path `{base}` -> `{tip}` has no actuated joint")]
    NoJoints {
        /// The URDF source.
        file: String,
        /// The requested base link.
        base: String,
        /// The requested tip link.
        tip: String,
    },
    /// A joint on the path has a type this library does not model (floating, planar, spherical,
    /// or a `<mimic>` joint).
    #[error(
        "{file}: joint `{joint}`: type `{kind}` is not supported (only revolute, continuous, prismatic, fixed)"
    )]
    UnsupportedJoint {
        /// The URDF source.
        file: String,
        /// The joint.
        joint: String,
        /// What it is, e.g. "type `floating`".
        kind: String,
    },
    /// A joint's numbers are unusable (zero or non-finite axis, bad limits, non-finite origin).
    #[error("{file}: joint `{joint}`: {reason}")]
    InvalidJoint {
        /// The URDF source.
        file: String,
        /// The joint.
        joint: String,
        /// What is wrong.
        reason: String,
    },
    /// A link's collision geometry is unusable (non-positive or non-finite size).
    #[error("{file}: link `{link}`: {reason}")]
    InvalidGeometry {
        /// The URDF source.
        file: String,
        /// The link.
        link: String,
        /// What is wrong.
        reason: String,
    },
}
