//! PDO vocabulary of the emulated drives: mapping entries, the per-axis object offsets and the
//! factory-default mapping (which is also the only one of a fixed-PDO drive).
//!
//! Axis `a` of a multi-axis drive uses the CiA 402 objects at `0x6000 + 0x800 * a` (the profile's
//! "logical device" offset) and the PDOs `0x1600 + 0x10 * a` / `0x1A00 + 0x10 * a`.

/// One mapped object.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Entry {
    /// Object index.
    pub index: u16,
    /// Sub-index.
    pub subindex: u8,
    /// Length in bits.
    pub bits: u8,
}

impl Entry {
    /// An entry.
    pub const fn new(index: u16, subindex: u8, bits: u8) -> Self {
        Self {
            index,
            subindex,
            bits,
        }
    }

    /// From the 32-bit mapping value `index << 16 | subindex << 8 | bits`.
    pub fn from_value(v: u32) -> Self {
        Self {
            index: (v >> 16) as u16,
            subindex: (v >> 8) as u8,
            bits: v as u8,
        }
    }

    /// The 32-bit mapping value.
    pub fn value(&self) -> u32 {
        (u32::from(self.index) << 16) | (u32::from(self.subindex) << 8) | u32::from(self.bits)
    }
}

/// The object offset of axis `a`.
pub fn axis_offset(a: u8) -> u16 {
    0x800 * u16::from(a)
}

/// RxPDO of axis `a`.
pub fn rx_index(a: u8) -> u16 {
    0x1600 + 0x10 * u16::from(a)
}

/// TxPDO of axis `a`.
pub fn tx_index(a: u8) -> u16 {
    0x1A00 + 0x10 * u16::from(a)
}

/// The CoE data type code of an unsigned object of `bits` bits.
pub fn data_type(bits: u8) -> u8 {
    match bits {
        1 => 0x01,
        8 => 0x05,
        16 => 0x06,
        _ => 0x07,
    }
}

/// CiA 402 objects of axis 0 (before the offset).
pub mod obj {
    /// Error code (u16, TxPDO).
    pub const ERROR_CODE: u16 = 0x603F;
    /// Controlword (u16, RxPDO).
    pub const CONTROLWORD: u16 = 0x6040;
    /// Statusword (u16, TxPDO).
    pub const STATUSWORD: u16 = 0x6041;
    /// Quick stop option code (i16).
    pub const QUICK_STOP_OPTION: u16 = 0x605A;
    /// Modes of operation (i8, RxPDO).
    pub const MODE: u16 = 0x6060;
    /// Modes of operation display (i8, TxPDO).
    pub const MODE_DISPLAY: u16 = 0x6061;
    /// Position actual value (i32, TxPDO).
    pub const POSITION_ACTUAL: u16 = 0x6064;
    /// Velocity actual value (i32, TxPDO).
    pub const VELOCITY_ACTUAL: u16 = 0x606C;
    /// Target torque (i16, 0.1 % of rated torque, RxPDO).
    pub const TARGET_TORQUE: u16 = 0x6071;
    /// Torque actual value (i16, TxPDO).
    pub const TORQUE_ACTUAL: u16 = 0x6077;
    /// Target position (i32, RxPDO).
    pub const TARGET_POSITION: u16 = 0x607A;
    /// Target velocity (i32, RxPDO).
    pub const TARGET_VELOCITY: u16 = 0x60FF;
    /// Supported drive modes (u32).
    pub const SUPPORTED_MODES: u16 = 0x6502;
    /// Abort connection option code (i16).
    pub const ABORT_CONNECTION: u16 = 0x6007;
}

/// The mappable objects of one axis: `(index, bits, is_rx)` before the axis offset.
pub const AXIS_OBJECTS: [(u16, u8, bool); 11] = [
    (obj::CONTROLWORD, 16, true),
    (obj::MODE, 8, true),
    (obj::TARGET_POSITION, 32, true),
    (obj::TARGET_VELOCITY, 32, true),
    (obj::TARGET_TORQUE, 16, true),
    (obj::STATUSWORD, 16, false),
    (obj::MODE_DISPLAY, 8, false),
    (obj::POSITION_ACTUAL, 32, false),
    (obj::VELOCITY_ACTUAL, 32, false),
    (obj::TORQUE_ACTUAL, 16, false),
    (obj::ERROR_CODE, 16, false),
];

/// The factory-default mapping of axis `a`: `(rx, tx)`.
///
/// RxPDO: controlword, target position, target velocity, target torque, mode (13 bytes);
/// TxPDO: statusword, position actual, velocity actual, torque actual, mode display, error code
/// (15 bytes).
pub fn default_mapping(a: u8) -> (Vec<Entry>, Vec<Entry>) {
    let o = axis_offset(a);
    let rx = vec![
        Entry::new(obj::CONTROLWORD + o, 0, 16),
        Entry::new(obj::TARGET_POSITION + o, 0, 32),
        Entry::new(obj::TARGET_VELOCITY + o, 0, 32),
        Entry::new(obj::TARGET_TORQUE + o, 0, 16),
        Entry::new(obj::MODE + o, 0, 8),
    ];
    let tx = vec![
        Entry::new(obj::STATUSWORD + o, 0, 16),
        Entry::new(obj::POSITION_ACTUAL + o, 0, 32),
        Entry::new(obj::VELOCITY_ACTUAL + o, 0, 32),
        Entry::new(obj::TORQUE_ACTUAL + o, 0, 16),
        Entry::new(obj::MODE_DISPLAY + o, 0, 8),
        Entry::new(obj::ERROR_CODE + o, 0, 16),
    ];
    (rx, tx)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mapping_values_and_offsets() {
        let e = Entry::new(0x6840, 0, 16);
        assert_eq!(e.value(), 0x6840_0010);
        assert_eq!(Entry::from_value(0x607A_0020), Entry::new(0x607A, 0, 32));
        let (rx, tx) = default_mapping(1);
        assert_eq!(rx[0].index, 0x6840);
        assert_eq!(tx[1].index, 0x6864);
        let bytes = |v: &[Entry]| v.iter().map(|e| usize::from(e.bits) / 8).sum::<usize>();
        assert_eq!((bytes(&rx), bytes(&tx)), (13, 15));
        assert_eq!((rx_index(1), tx_index(2)), (0x1610, 0x1A20));
    }
}
