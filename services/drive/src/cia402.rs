//! The CiA 402 (IEC 61800-7-201) drive vocabulary both sides of the bus speak: the statusword
//! and controlword bits, the controlword commands, the power state machine's states decoded
//! from (and encoded into) a statusword, and the modes of operation.
//!
//! The state machine's *behaviour* lives with each side: the main device's (which controlword
//! moves a drive towards a target) in the ethercat stage, the drive's (how a controlword moves
//! the drive) in the simulator.
//!
//! | state | statusword (bits 6, 5, 3..0) |
//! |---|---|
//! | Not ready to switch on | `x0xx 0000` |
//! | Switch on disabled | `x1xx 0000` |
//! | Ready to switch on | `x01x 0001` |
//! | Switched on | `x01x 0011` |
//! | Operation enabled | `x01x 0111` |
//! | Quick stop active | `x00x 0111` |
//! | Fault reaction active | `x0xx 1111` |
//! | Fault | `x0xx 1000` |
//!
//! ```
//! use touchplan_drive::cia402::{DriveState, statusword};
//! assert_eq!(DriveState::from_statusword(0x0237), DriveState::OperationEnabled);
//! let sw = DriveState::SwitchedOn.statusword_bits() | statusword::VOLTAGE_ENABLED;
//! assert_eq!(DriveState::from_statusword(sw), DriveState::SwitchedOn);
//! ```

use serde::Deserialize;

/// Statusword bits (0x6041).
pub mod statusword {
    /// Ready to switch on.
    pub const READY_TO_SWITCH_ON: u16 = 1 << 0;
    /// Switched on.
    pub const SWITCHED_ON: u16 = 1 << 1;
    /// Operation enabled.
    pub const OPERATION_ENABLED: u16 = 1 << 2;
    /// Fault.
    pub const FAULT: u16 = 1 << 3;
    /// Voltage enabled (the power stage has power).
    pub const VOLTAGE_ENABLED: u16 = 1 << 4;
    /// Quick stop (active LOW: 1 = no quick stop).
    pub const QUICK_STOP: u16 = 1 << 5;
    /// Switch on disabled.
    pub const SWITCH_ON_DISABLED: u16 = 1 << 6;
    /// Warning.
    pub const WARNING: u16 = 1 << 7;
    /// Remote (the drive follows the controlword).
    pub const REMOTE: u16 = 1 << 9;
    /// Target reached.
    pub const TARGET_REACHED: u16 = 1 << 10;
    /// Internal limit active.
    pub const INTERNAL_LIMIT: u16 = 1 << 11;
    /// Cyclic synchronous modes: the drive follows the command value.
    pub const FOLLOWS_COMMAND: u16 = 1 << 12;
}

/// Controlword (0x6040): the bits ([`bit`]) and the commands of the state machine.
pub mod controlword {
    /// The single bits.
    pub mod bit {
        /// Switch on.
        pub const SWITCH_ON: u16 = 1 << 0;
        /// Enable voltage.
        pub const ENABLE_VOLTAGE: u16 = 1 << 1;
        /// Quick stop (active LOW).
        pub const QUICK_STOP: u16 = 1 << 2;
        /// Enable operation.
        pub const ENABLE_OPERATION: u16 = 1 << 3;
        /// Fault reset (rising edge).
        pub const FAULT_RESET: u16 = 1 << 7;
    }
    /// Shutdown: -> Ready to switch on (transitions 2, 6, 8).
    pub const SHUTDOWN: u16 = 0x0006;
    /// Switch on: -> Switched on (3).
    pub const SWITCH_ON: u16 = 0x0007;
    /// Disable operation: -> Switched on (5).
    pub const DISABLE_OPERATION: u16 = 0x0007;
    /// Enable operation: -> Operation enabled (4).
    pub const ENABLE_OPERATION: u16 = 0x000F;
    /// Disable voltage: -> Switch on disabled (7, 9, 10, 12).
    pub const DISABLE_VOLTAGE: u16 = 0x0000;
    /// Quick stop: -> Quick stop active (11).
    pub const QUICK_STOP: u16 = 0x0002;
    /// Fault reset (rising edge of bit 7): Fault -> Switch on disabled (15).
    pub const FAULT_RESET: u16 = 0x0080;
}

/// Modes of operation codes (0x6060 / 0x6061).
pub mod mode {
    /// Cyclic synchronous position.
    pub const CSP: i8 = 8;
    /// Cyclic synchronous velocity.
    pub const CSV: i8 = 9;
    /// Cyclic synchronous torque.
    pub const CST: i8 = 10;
}

/// Error codes (0x603F, CiA 301 emergency error codes) the project uses.
pub mod error_code {
    /// No error.
    pub const NONE: u16 = 0;
    /// Process data watchdog expired (CiA 301 "life guard error or heartbeat error").
    pub const WATCHDOG: u16 = 0x8130;
}

/// The drive's state, decoded from the statusword.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DriveState {
    /// xxxx xxxx x0xx 0000.
    NotReadyToSwitchOn,
    /// xxxx xxxx x1xx 0000.
    SwitchOnDisabled,
    /// xxxx xxxx x01x 0001.
    ReadyToSwitchOn,
    /// xxxx xxxx x01x 0011.
    SwitchedOn,
    /// xxxx xxxx x01x 0111.
    OperationEnabled,
    /// xxxx xxxx x00x 0111.
    QuickStopActive,
    /// xxxx xxxx x0xx 1111.
    FaultReactionActive,
    /// xxxx xxxx x0xx 1000.
    Fault,
    /// A bit pattern the profile does not define.
    Unknown,
}

impl DriveState {
    /// Decodes a statusword.
    pub fn from_statusword(sw: u16) -> Self {
        match sw & 0x4F {
            0x00 => return Self::NotReadyToSwitchOn,
            0x40 => return Self::SwitchOnDisabled,
            0x0F => return Self::FaultReactionActive,
            0x08 => return Self::Fault,
            _ => {}
        }
        match sw & 0x6F {
            0x21 => Self::ReadyToSwitchOn,
            0x23 => Self::SwitchedOn,
            0x27 => Self::OperationEnabled,
            0x07 => Self::QuickStopActive,
            _ => Self::Unknown,
        }
    }

    /// The state bits of a statusword in this state (bits 0..3, 5, 6; without bits 4, 7, 9..15).
    /// [`DriveState::Unknown`] has none: `0x0001`, a pattern the profile does not define.
    pub fn statusword_bits(self) -> u16 {
        use statusword::*;
        match self {
            Self::NotReadyToSwitchOn => 0x0000,
            Self::SwitchOnDisabled => SWITCH_ON_DISABLED,
            Self::ReadyToSwitchOn => QUICK_STOP | READY_TO_SWITCH_ON,
            Self::SwitchedOn => QUICK_STOP | READY_TO_SWITCH_ON | SWITCHED_ON,
            Self::OperationEnabled => {
                QUICK_STOP | READY_TO_SWITCH_ON | SWITCHED_ON | OPERATION_ENABLED
            }
            Self::QuickStopActive => READY_TO_SWITCH_ON | SWITCHED_ON | OPERATION_ENABLED,
            Self::FaultReactionActive => {
                READY_TO_SWITCH_ON | SWITCHED_ON | OPERATION_ENABLED | FAULT
            }
            Self::Fault => FAULT,
            Self::Unknown => READY_TO_SWITCH_ON,
        }
    }

    /// A fault or a fault reaction.
    pub fn is_fault(self) -> bool {
        matches!(self, Self::Fault | Self::FaultReactionActive)
    }

    /// States in which the motor has torque (the brake is released).
    pub fn has_torque(self) -> bool {
        matches!(
            self,
            Self::OperationEnabled | Self::QuickStopActive | Self::FaultReactionActive
        )
    }

    /// Lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::NotReadyToSwitchOn => "not ready to switch on",
            Self::SwitchOnDisabled => "switch on disabled",
            Self::ReadyToSwitchOn => "ready to switch on",
            Self::SwitchedOn => "switched on",
            Self::OperationEnabled => "operation enabled",
            Self::QuickStopActive => "quick stop active",
            Self::FaultReactionActive => "fault reaction active",
            Self::Fault => "fault",
            Self::Unknown => "unknown",
        }
    }
}

/// The drives' operating mode (CiA 402 object 0x6060).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OperatingMode {
    /// Cyclic synchronous velocity (0x6060 = 9): the stage sends target velocities.
    Csv,
    /// Cyclic synchronous position (0x6060 = 8): the stage sends target positions (integrated
    /// from velocity commands, or the commanded positions).
    Csp,
    /// Cyclic synchronous torque (0x6060 = 10): the stage closes the velocity loop and sends
    /// target torques (0x6071).
    Cst,
}

impl OperatingMode {
    /// The 0x6060 code.
    pub fn code(self) -> i8 {
        match self {
            Self::Csv => mode::CSV,
            Self::Csp => mode::CSP,
            Self::Cst => mode::CST,
        }
    }

    /// Lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Csv => "csv",
            Self::Csp => "csp",
            Self::Cst => "cst",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::DriveState::*;
    use super::*;

    // Representative statuswords (with and without the don't-care bits set).
    const SW: [(u16, DriveState); 9] = [
        (0x0000, NotReadyToSwitchOn),
        (0x0250, SwitchOnDisabled),
        (0x0231, ReadyToSwitchOn),
        (0x0233, SwitchedOn),
        (0x0637, OperationEnabled),
        (0x0217, QuickStopActive),
        (0x023F, FaultReactionActive),
        (0x0218, Fault),
        (0x0001, Unknown),
    ];

    #[test]
    fn decodes_every_state() {
        for (sw, state) in SW {
            assert_eq!(DriveState::from_statusword(sw), state, "{sw:#06x}");
        }
        // the minimal patterns
        assert_eq!(DriveState::from_statusword(0x40), SwitchOnDisabled);
        assert_eq!(DriveState::from_statusword(0x21), ReadyToSwitchOn);
        assert_eq!(DriveState::from_statusword(0x23), SwitchedOn);
        assert_eq!(DriveState::from_statusword(0x27), OperationEnabled);
        assert_eq!(DriveState::from_statusword(0x07), QuickStopActive);
        assert_eq!(DriveState::from_statusword(0x0F), FaultReactionActive);
        assert_eq!(DriveState::from_statusword(0x08), Fault);
        assert!(Fault.is_fault() && FaultReactionActive.is_fault() && !OperationEnabled.is_fault());
    }

    #[test]
    fn encoding_round_trips_with_any_other_bits() {
        // The table of the profile (the minimal patterns, written out independently).
        let table = [
            (NotReadyToSwitchOn, 0x00),
            (SwitchOnDisabled, 0x40),
            (ReadyToSwitchOn, 0x21),
            (SwitchedOn, 0x23),
            (OperationEnabled, 0x27),
            (QuickStopActive, 0x07),
            (FaultReactionActive, 0x0F),
            (Fault, 0x08),
        ];
        for (state, bits) in table {
            assert_eq!(state.statusword_bits(), bits, "{state:?}");
            // bits 4, 7, 8..15 are not state bits
            for extra in [0u16, 0x0010, 0x0080, 0x0200, 0x1E00, 0xFF90] {
                assert_eq!(
                    DriveState::from_statusword(bits | extra),
                    state,
                    "{extra:#x}"
                );
            }
        }
        assert_eq!(
            DriveState::from_statusword(Unknown.statusword_bits()),
            Unknown
        );
    }

    #[test]
    fn torque_and_modes() {
        assert!(OperationEnabled.has_torque() && QuickStopActive.has_torque());
        assert!(FaultReactionActive.has_torque() && !Fault.has_torque());
        assert!(!SwitchedOn.has_torque());
        assert_eq!(OperatingMode::Csv.code(), 9);
        assert_eq!(OperatingMode::Csp.code(), 8);
        assert_eq!(OperatingMode::Cst.code(), 10);
        assert_eq!(
            controlword::ENABLE_OPERATION,
            controlword::bit::SWITCH_ON
                | controlword::bit::ENABLE_VOLTAGE
                | controlword::bit::QUICK_STOP
                | controlword::bit::ENABLE_OPERATION
        );
    }
}
