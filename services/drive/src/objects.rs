//! The CiA 402 (IEC 61800-7-201) and CiA 301 objects the project knows: indices and, for the
//! cyclic ones, their sizes.

/// Controlword (u16, output).
pub const CONTROLWORD: u16 = 0x6040;
/// Statusword (u16, input).
pub const STATUSWORD: u16 = 0x6041;
/// Modes of operation (i8, output).
pub const MODE: u16 = 0x6060;
/// Modes of operation display (i8, input).
pub const MODE_DISPLAY: u16 = 0x6061;
/// Position actual value (i32, input).
pub const POSITION_ACTUAL: u16 = 0x6064;
/// Velocity actual value (i32, input).
pub const VELOCITY_ACTUAL: u16 = 0x606C;
/// Target position (i32, output).
pub const TARGET_POSITION: u16 = 0x607A;
/// Target velocity (i32, output).
pub const TARGET_VELOCITY: u16 = 0x60FF;
/// Error code (u16, input).
pub const ERROR_CODE: u16 = 0x603F;
/// Abort connection option code (i16, written in PRE-OP).
pub const ABORT_CONNECTION_OPTION: u16 = 0x6007;

/// The first RxPDO mapping object (main device -> drive).
pub const RXPDO_MAPPING: u16 = 0x1600;
/// The first TxPDO mapping object (drive -> main device).
pub const TXPDO_MAPPING: u16 = 0x1A00;
/// SyncManager 2 (outputs) PDO assignment.
pub const SM2_ASSIGNMENT: u16 = 0x1C12;
/// SyncManager 3 (inputs) PDO assignment.
pub const SM3_ASSIGNMENT: u16 = 0x1C13;

/// At most this many entries per PDO.
pub const MAX_PDO_ENTRIES: usize = 16;

/// The bit size of an object the stage knows (sub-index 0), `None` for others.
pub fn known_bits(index: u16) -> Option<u8> {
    Some(match index {
        CONTROLWORD | STATUSWORD | ERROR_CODE => 16,
        MODE | MODE_DISPLAY => 8,
        POSITION_ACTUAL | VELOCITY_ACTUAL | TARGET_POSITION | TARGET_VELOCITY => 32,
        _ => return None,
    })
}
