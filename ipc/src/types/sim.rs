//! The simulator's topics: [`SimControl`] (loads, fault injection) and [`DriveGuard`] (its
//! drive-side check).

use super::*;
use crate::contract::contract;
use iceoryx2::prelude::ZeroCopySend;

contract! {
    /// A command to the simulator: loads, fault injection. Ignored on target.
    pub struct SimControl as "touchplan.SimControl.v1" {
        /// Sample header.
        pub header: Header,
        /// [`SimControl::COVER_FORCE`] and the other operations.
        #[json(code = crate::names::SIM_CONTROL_OP)]
        pub op: u32,
        /// Operation target (module or drive index).
        pub target: u32,
        /// Operation arguments.
        pub value: [f64; 6],
    }
}

impl SimControl {
    /// Apply an external force on a module's cover: `value[0..3]` force in the module frame (N),
    /// `value[3..6]` point of application in the module frame (m).
    pub const COVER_FORCE: u32 = 1;
    /// Remove the external cover force.
    pub const CLEAR_COVER_FORCE: u32 = 2;
    /// Drop CAN frames with probability `value[0]`.
    pub const CAN_DROP: u32 = 3;
    /// Corrupt one byte of CAN frames with probability `value[0]`.
    pub const CAN_CORRUPT: u32 = 4;
    /// Stall the CAN bus (`value[0]` != 0) or resume it.
    pub const CAN_STALL: u32 = 5;
    /// Raise a fault in drive `target`.
    pub const DRIVE_FAULT: u32 = 6;
    /// Clear every injected fault.
    pub const CLEAR_FAULTS: u32 = 7;
    /// Enable (`value[0]` != 0) or disable the elastic obstacle of the scene.
    pub const OBSTACLE: u32 = 8;
    /// Lose the next `value[0]` bus exchanges (1 ..= 60000): the drives keep their last outputs,
    /// the ethercat stage gets no answer (an EtherCAT exchange timeout). Past the drives'
    /// process-data watchdog they fault.
    pub const EXCHANGE_STALL: u32 = 9;
    /// From now on drive `target`'s position actual reads `value[0]` (joint units) off the
    /// joint's true position (an encoder fault: a joint state out of its limits); 0 clears.
    pub const ENCODER_OFFSET: u32 = 10;
}

contract! {
    /// The simulator's drive-side check of every exchange it took: what a real drive would see
    /// and a safety monitor on the bus would flag. Published by the sim stage (`sim/drive_guard`)
    /// at least every 10 exchanges and whenever a count changes; the end-to-end tests assert that
    /// the violation counts stay zero through every fault they inject.
    pub struct DriveGuard as "touchplan.DriveGuard.v1" {
        /// `cycle` = the newest exchange's cycle.
        pub header: Header,
        /// Exchanges taken (answered or lost).
        pub exchanges: u64,
        /// Exchanges left unanswered on purpose (`SimControl::EXCHANGE_STALL`).
        pub lost: u64,
        /// Drive outputs with a target velocity beyond the drive's `max_velocity` (one per drive
        /// and exchange).
        pub over_velocity: u64,
        /// Drive outputs in cyclic synchronous position whose target lies outside the drive's
        /// range (one per drive and exchange).
        pub outside_range: u64,
        /// Drive outputs in cyclic synchronous position whose target jumps farther than
        /// `max_velocity * dt` from the previous target (one per drive and exchange).
        pub position_jumps: u64,
        /// Number of drives.
        pub count: u32,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u32,
        /// Per drive, the largest |target velocity| seen while powered (joint units / s).
        #[json(count = count)]
        pub peak_velocity: [f64; MAX_JOINTS],
        /// Per drive, its `max_velocity` (joint units / s).
        #[json(count = count)]
        pub max_velocity: [f64; MAX_JOINTS],
    }
}

impl DriveGuard {
    /// The sum of every violation count.
    pub fn violations(&self) -> u64 {
        self.over_velocity + self.outside_range + self.position_jumps
    }
}
