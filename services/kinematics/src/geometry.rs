//! Collision shapes of the chain's links (URDF `<collision>`), for scenes and distance costs.

use nalgebra::Vector3;

use crate::LinkRef;

/// A primitive collision shape, centred on its frame (URDF conventions: cylinders and capsules
/// along the frame's z axis).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// Box with full edge lengths `size` (x, y, z).
    Box {
        /// Edge lengths, m.
        size: Vector3<f64>,
    },
    /// Cylinder along z.
    Cylinder {
        /// Radius, m.
        radius: f64,
        /// Length along z, m.
        length: f64,
    },
    /// Capsule along z (`length` between the sphere centres).
    Capsule {
        /// Radius, m.
        radius: f64,
        /// Length along z, m.
        length: f64,
    },
    /// Sphere.
    Sphere {
        /// Radius, m.
        radius: f64,
    },
}

/// One collision shape attached to a link.
#[derive(Clone, Debug, PartialEq)]
pub struct Collision {
    /// URDF link name.
    pub link: String,
    /// The shape's frame (the link frame plus the `<collision><origin>`).
    pub frame: LinkRef,
    /// The shape.
    pub shape: Shape,
}
