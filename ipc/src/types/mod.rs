//! Every sample type that crosses a process boundary.
//!
//! All types are `#[repr(C)]`, fixed size, without implicit padding, and carry an explicit
//! versioned iceoryx2 type name `touchplan.<Name>.v<N>`. Change a layout: bump its version (the
//! test `layout_is_documented` fails otherwise) and regenerate `ipc/LAYOUT.md`.
//!
//! Conventions: SI units (m, rad, N, N m, s), times in nanoseconds of `CLOCK_MONOTONIC`,
//! vectors as `[f64; 3]` (x, y, z) in the frame each field names, booleans as bit flags.
//!
//! One area a file; every type is re-exported here (and from the crate root).

mod bridge;
mod can;
mod clock;
mod drive;
mod goal;
mod header;
mod joint;
mod sim;
mod supervisor;
mod tactile;
mod text;

pub use bridge::*;
pub use can::*;
pub use clock::*;
pub use drive::*;
pub use goal::*;
pub use header::*;
pub use joint::*;
pub use sim::*;
pub use supervisor::*;
pub use tactile::*;
pub use text::*;

/// Capacity of every joint array. Any serial chain up to this many actuated joints fits.
pub const MAX_JOINTS: usize = 16;
/// Capacity of the contact array of [`ContactForce`] (one contact module per link).
pub const MAX_CONTACTS: usize = 4;
/// Capacity of the way-point list of [`TaskGoal`].
pub const MAX_WAYPOINTS: usize = 16;
/// Length of a stage name in a [`Heartbeat`] (UTF-8, zero padded).
pub const STAGE_NAME_LEN: usize = 32;
/// Length of the text fields of the control service (bytes).
pub const CONTROL_TEXT_LEN: usize = 96;
/// Stages a supervisor's status table holds.
pub const MAX_STAGES: usize = 16;
/// Data capacity of a [`CanFrame`] (CAN FD).
pub const CAN_MAX_DATA: usize = 64;
/// Keys a [`BridgeStatus`] reports one by one.
pub const MAX_BRIDGE_KEYS: usize = 8;
