//! Joint space: [`JointState`] (the ethercat stage's measurement) and [`JointCommand`] (the
//! planner's command).

use super::*;
use crate::contract::contract;
use iceoryx2::prelude::ZeroCopySend;

contract! {
    /// The joint state of cycle k, published by the ethercat stage right after the exchange.
    pub struct JointState as "touchplan.JointState.v1" {
        /// `cycle` = k, `t_cycle_ns` = the tick of cycle k.
        pub header: Header,
        /// Number of joints.
        pub count: u32,
        /// [`JointState::POWERED`] and the other flags.
        #[json(flags = crate::names::JOINT_STATE_FLAGS)]
        pub flags: u32,
        /// Joint positions (m or rad).
        #[json(count = count)]
        pub position: [f64; MAX_JOINTS],
        /// Joint velocities (m/s or rad/s).
        #[json(count = count)]
        pub velocity: [f64; MAX_JOINTS],
        /// CiA 402 statusword of each joint's drive.
        #[json(count = count)]
        pub statusword: [u16; MAX_JOINTS],
        /// Cycle of the command applied in this exchange (0: none).
        pub cmd_cycle: u64,
        /// `t_produced_ns` of that command.
        pub cmd_t_produced_ns: u64,
        /// Deadline misses since start.
        pub deadline_misses: u64,
        /// Misses in a row right now.
        pub consecutive_misses: u32,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u32,
    }
}

impl JointState {
    /// The power relay is energized.
    pub const POWERED: u32 = 1;
    /// All drives are in Operation Enabled.
    pub const ENABLED: u32 = 2;
    /// Commands are missing: the stage is ramping to or holding zero velocity.
    pub const HOLDING: u32 = 4;
    /// A command was clamped to the joint or velocity limits, or a non-finite value dropped.
    pub const CLAMPED: u32 = 8;
    /// A drive reports a fault.
    pub const FAULT: u32 = 16;
    /// The bus exchange of this cycle failed (no answer, bad working counter): the positions and
    /// velocities are the last good inputs.
    pub const INPUTS_STALE: u32 = 1 << 8;
    /// The bus is lost (no good exchange for the EtherCAT stage's `bus_lost_ms`): the drive
    /// states are unknown and `statusword` is 0; the stage reports Fault.
    pub const BUS_LOST: u32 = 1 << 9;
    /// The bus is back after a loss and the drives are held disabled until power is commanded
    /// on again (a `power/command` cut followed by an energize: `touchplan power on`).
    pub const ENABLE_INHIBITED: u32 = 1 << 10;
    /// Lockstep only: a phase wait of the cycle master ended at its bound since the previous
    /// joint state (a stage or an observer did not acknowledge in time: the run depends on the
    /// host from here on).
    pub const LOCKSTEP_LATE: u32 = 1 << 11;
}

contract! {
    /// The joint command of cycle k, published by the planner; applied at tick k+1.
    pub struct JointCommand as "touchplan.JointCommand.v1" {
        /// `cycle` = k (the joint state it was computed from).
        pub header: Header,
        /// Number of joints.
        pub count: u32,
        /// [`JointCommand::VELOCITY`] or [`JointCommand::POSITION`].
        #[json(code = crate::names::COMMAND_MODE)]
        pub mode: u32,
        /// Joint velocities (m/s or rad/s); used in velocity mode, feed-forward in position mode.
        #[json(count = count)]
        pub velocity: [f64; MAX_JOINTS],
        /// Joint positions (m or rad); used in position mode.
        #[json(count = count)]
        pub position: [f64; MAX_JOINTS],
    }
}

impl JointCommand {
    /// Cyclic synchronous velocity.
    pub const VELOCITY: u32 = 1;
    /// Cyclic synchronous position.
    pub const POSITION: u32 = 2;
}
