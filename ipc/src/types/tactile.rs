//! The tactile path: [`TactileSample`] (one module's wrench), [`Contact`] and
//! [`ContactForce`] (the filter stage's output).

use super::*;
use crate::contract::contract;
use iceoryx2::prelude::ZeroCopySend;

contract! {
    /// The wrench one tactile module measured, eqs. (1)-(5) of the paper, at sensor rate.
    pub struct TactileSample as "touchplan.TactileSample.v1" {
        /// `cycle` is the joint-state cycle whose orientation was used for gravity compensation.
        pub header: Header,
        /// Contact module id (index in the tactile configuration).
        pub module: u32,
        /// [`TactileSample::VALID`] and the other flags.
        #[json(flags = crate::names::TACTILE_FLAGS)]
        pub flags: u32,
        /// The module's rolling counter of this reading.
        pub reading_counter: u32,
        /// Bit i set: sensor i is saturated (at 0 or near its range).
        pub saturated_mask: u32,
        /// Bad frames since start, all kinds.
        pub bad_frames: u64,
        /// The 8 one-axis sensor forces after calibration (N, compression positive).
        pub sensor_forces: [f64; 8],
        /// F_sen, eq. (3), in the module frame (N).
        pub force: [f64; 3],
        /// tau_p, eq. (4), about the module origin, in the module frame (N m).
        pub torque: [f64; 3],
        /// r_hat, eq. (5): the point of the line of action closest to the module origin (m).
        pub line_point: [f64; 3],
        /// The contact point used downstream, in the module frame (m).
        pub contact_point: [f64; 3],
        /// F_sen rotated into the world frame (N).
        pub force_world: [f64; 3],
        /// Orientation of the module frame in the world used for gravity compensation (x, y, z, w).
        pub orientation: [f64; 4],
    }
}

impl TactileSample {
    /// The sample holds a wrench computed from a complete, good reading.
    pub const VALID: u32 = 1;
    /// At least one sensor is saturated: the wrench is a lower bound.
    pub const SATURATED: u32 = 2;
    /// No complete reading within the configured time: the wrench fields are zero.
    pub const STALE: u32 = 4;
    /// Gravity compensation used a fresh link orientation.
    pub const GRAVITY_COMPENSATED: u32 = 8;
    /// The link orientation was not available or old (no joint state).
    pub const ORIENTATION_STALE: u32 = 16;
    /// `contact_point` is the point on the cover of eq. (7), resolved from the wrench; without
    /// the flag it is the module's fixed point (the centre of link 4).
    pub const CONTACT_POINT_VALID: u32 = 32;
}

contract! {
    /// One filtered contact: what the planner's controllers use.
    pub struct Contact as "touchplan.Contact.v1" {
        /// Contact module id (as in [`TactileSample::module`]).
        pub module: u32,
        /// [`Contact::VALID`] and the other flags.
        #[json(flags = crate::names::CONTACT_FLAGS)]
        pub flags: u32,
        /// `header.seq` of the newest tactile sample used.
        pub source_seq: u64,
        /// `header.t_produced_ns` of that tactile sample.
        pub source_t_ns: u64,
        /// Filtered sensor force F_sen (low-pass + direction filter), world frame (N).
        pub force_sen: [f64; 3],
        /// F_p after the force threshold, eq. (35), world frame (N); zero without contact.
        pub force_p: [f64; 3],
        /// The contact point in the module frame (m).
        pub contact_point: [f64; 3],
    }
}

impl Contact {
    /// The contact data is fresh and filtered.
    pub const VALID: u32 = 1;
    /// No fresh tactile data: forces are zero, not an old force.
    pub const STALE: u32 = 2;
    /// `force_p` already has eq. (35) applied.
    pub const THRESHOLD_APPLIED: u32 = 4;
    /// `|force_sen| > F_th`: in contact.
    pub const IN_CONTACT: u32 = 8;
    /// A sensor of the module is saturated.
    pub const SATURATED: u32 = 16;
}

contract! {
    /// The contact forces of cycle k, published by the filter stage.
    pub struct ContactForce as "touchplan.ContactForce.v1" {
        /// `cycle` = k.
        pub header: Header,
        /// Number of valid entries in `contacts`.
        pub count: u32,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u32,
        /// One entry per contact module.
        #[json(count = count)]
        pub contacts: [Contact; MAX_CONTACTS],
    }
}
