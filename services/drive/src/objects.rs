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
/// Abort connection option code (i16, written in PRE-OP; optional in CiA 402).
pub const ABORT_CONNECTION_OPTION: u16 = 0x6007;
/// Target torque (i16, 0.1 % of the rated torque, output).
pub const TARGET_TORQUE: u16 = 0x6071;
/// Torque actual value (i16, 0.1 % of the rated torque, input).
pub const TORQUE_ACTUAL: u16 = 0x6077;
/// SyncManager 2 (outputs) synchronisation parameters: sub 1 sync mode (0 free run,
/// 1 SM-synchronous, 2 DC SYNC0), sub 2 cycle time (ns).
pub const SM2_SYNC: u16 = 0x1C32;
/// SyncManager 3 (inputs) synchronisation parameters.
pub const SM3_SYNC: u16 = 0x1C33;
/// Sync mode code of 0x1C32/0x1C33 sub 1: distributed clocks, SYNC0.
pub const SYNC_MODE_DC_SYNC0: u16 = 2;

/// The object offset between the axes of a multi-axis drive (CiA 402 "logical devices"):
/// axis `a` has its profile objects at `0x6000 + 0x800 * a`.
pub const AXIS_OFFSET: u16 = 0x800;
/// Most axes a drive's profile area has room for (0x6000..0x9FFF).
pub const MAX_AXES: u8 = 8;

/// Object `index` (an axis-0 profile index) of axis `axis`.
pub const fn of_axis(index: u16, axis: u8) -> u16 {
    index + AXIS_OFFSET * axis as u16
}

/// The axis-0 index of a profile object of axis `axis`, `None` when `index` is another
/// axis's profile object; objects outside the profile area (0x6000..0x9FFF) are returned as
/// they are.
pub fn axis_relative(index: u16, axis: u8) -> Option<u16> {
    if !(0x6000..0xA000).contains(&index) {
        return Some(index);
    }
    let base = of_axis(0x6000, axis);
    (base..base + AXIS_OFFSET)
        .contains(&index)
        .then(|| index - AXIS_OFFSET * u16::from(axis))
}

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
        CONTROLWORD | STATUSWORD | ERROR_CODE | TARGET_TORQUE | TORQUE_ACTUAL => 16,
        MODE | MODE_DISPLAY => 8,
        POSITION_ACTUAL | VELOCITY_ACTUAL | TARGET_POSITION | TARGET_VELOCITY => 32,
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_offsets() {
        assert_eq!(of_axis(CONTROLWORD, 1), 0x6840);
        assert_eq!(axis_relative(0x6840, 1), Some(0x6040));
        assert_eq!(axis_relative(0x6040, 1), None, "axis 0's object");
        assert_eq!(axis_relative(0x7041, 2), Some(0x6041));
        assert_eq!(axis_relative(0x2005, 3), Some(0x2005), "vendor object");
        assert_eq!(known_bits(TARGET_TORQUE), Some(16));
    }
}
