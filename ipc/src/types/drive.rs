//! Process data of the drives: [`DriveOutputs`], [`DriveInputs`], [`ProcessDataOut`],
//! [`ProcessDataIn`].

use super::*;
use crate::contract::contract;
use iceoryx2::prelude::ZeroCopySend;

contract! {
    /// Output process data of one drive (main device -> drive), CiA 402 objects.
    pub struct DriveOutputs as "touchplan.DriveOutputs.v1" {
        /// 0x6040 controlword.
        pub controlword: u16,
        /// 0x6060 modes of operation (8 = CSP, 9 = CSV).
        #[json(code = crate::names::CIA402_MODE)]
        pub mode: i8,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u8,
        /// 0x607A target position (counts).
        pub target_position: i32,
        /// 0x60FF target velocity (counts/s).
        pub target_velocity: i32,
    }
}

contract! {
    /// Input process data of one drive (drive -> main device), CiA 402 objects.
    pub struct DriveInputs as "touchplan.DriveInputs.v1" {
        /// 0x6041 statusword.
        pub statusword: u16,
        /// 0x6061 modes of operation display.
        #[json(code = crate::names::CIA402_MODE)]
        pub mode_display: i8,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u8,
        /// 0x6064 position actual value (counts).
        pub position_actual: i32,
        /// 0x606C velocity actual value (counts/s).
        pub velocity_actual: i32,
        /// 0x603F error code (0 = none).
        pub error_code: u16,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad2: u16,
    }
}

contract! {
    /// The outputs of one bus exchange (ethercat stage -> sim stage): one per 1 ms cycle.
    pub struct ProcessDataOut as "touchplan.ProcessDataOut.v1" {
        /// `cycle` = the exchange's tick.
        pub header: Header,
        /// Number of drives.
        pub count: u32,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u32,
        /// Per drive, in bus order.
        #[json(count = count)]
        pub drives: [DriveOutputs; MAX_JOINTS],
    }
}

contract! {
    /// The inputs of one bus exchange (sim stage -> ethercat stage).
    pub struct ProcessDataIn as "touchplan.ProcessDataIn.v1" {
        /// `cycle` = the cycle of the request answered.
        pub header: Header,
        /// Number of drives.
        pub count: u32,
        /// Working counter (as EtherCAT would count it: 3 per drive for a read-write PDO).
        pub working_counter: u16,
        /// [`ProcessDataIn::POWERED`].
        #[json(flags = crate::names::PROCESS_DATA_IN_FLAGS)]
        pub flags: u16,
        /// Per drive, in bus order.
        #[json(count = count)]
        pub drives: [DriveInputs; MAX_JOINTS],
    }
}

impl ProcessDataIn {
    /// The drives have power (the relay is energized).
    pub const POWERED: u16 = 1;
}
