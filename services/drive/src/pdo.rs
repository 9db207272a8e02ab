//! A drive's PDO mapping: the objects of its RxPDO (outputs, main device -> drive) and TxPDO
//! (inputs, drive -> main device), in image order.

use crate::objects;
use serde::Deserialize;

/// One object in a PDO mapping.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdoEntry {
    /// Object index (e.g. 0x6040).
    pub index: u16,
    /// Sub-index.
    #[serde(default)]
    pub subindex: u8,
    /// Size in bits (8, 16 or 32).
    pub bits: u8,
}

impl PdoEntry {
    /// An entry.
    pub const fn new(index: u16, subindex: u8, bits: u8) -> Self {
        Self {
            index,
            subindex,
            bits,
        }
    }

    /// The 32-bit mapping value written to 0x1600/0x1A00: index << 16 | subindex << 8 | bits.
    pub fn mapping_value(&self) -> u32 {
        (u32::from(self.index) << 16) | (u32::from(self.subindex) << 8) | u32::from(self.bits)
    }
}

/// The PDO mapping of one drive: the objects of its RxPDO (outputs, 0x1600) and TxPDO
/// (inputs, 0x1A00), in image order.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdoMapping {
    /// RxPDO (main device -> drive) entries.
    #[serde(default = "PdoMapping::default_outputs")]
    pub outputs: Vec<PdoEntry>,
    /// TxPDO (drive -> main device) entries.
    #[serde(default = "PdoMapping::default_inputs")]
    pub inputs: Vec<PdoEntry>,
}

impl PdoMapping {
    /// 0x6040 controlword u16, 0x60FF target velocity i32, 0x607A target position i32, 0x6060 mode i8.
    pub fn default_outputs() -> Vec<PdoEntry> {
        use objects::*;
        vec![
            PdoEntry::new(CONTROLWORD, 0, 16),
            PdoEntry::new(TARGET_VELOCITY, 0, 32),
            PdoEntry::new(TARGET_POSITION, 0, 32),
            PdoEntry::new(MODE, 0, 8),
        ]
    }

    /// 0x6041 statusword u16, 0x6064 position actual i32, 0x606C velocity actual i32,
    /// 0x6061 mode display i8.
    pub fn default_inputs() -> Vec<PdoEntry> {
        use objects::*;
        vec![
            PdoEntry::new(STATUSWORD, 0, 16),
            PdoEntry::new(POSITION_ACTUAL, 0, 32),
            PdoEntry::new(VELOCITY_ACTUAL, 0, 32),
            PdoEntry::new(MODE_DISPLAY, 0, 8),
        ]
    }

    /// Bytes of the output image of this drive.
    pub fn output_bytes(&self) -> usize {
        self.outputs.iter().map(|e| usize::from(e.bits) / 8).sum()
    }

    /// Bytes of the input image of this drive.
    pub fn input_bytes(&self) -> usize {
        self.inputs.iter().map(|e| usize::from(e.bits) / 8).sum()
    }
}

impl Default for PdoMapping {
    fn default() -> Self {
        Self {
            outputs: Self::default_outputs(),
            inputs: Self::default_inputs(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mapping_values_and_sizes() {
        assert_eq!(PdoEntry::new(0x6040, 0, 16).mapping_value(), 0x6040_0010);
        assert_eq!(PdoEntry::new(0x2000, 3, 32).mapping_value(), 0x2000_0320);
        let m = PdoMapping::default();
        assert_eq!((m.output_bytes(), m.input_bytes()), (11, 11));
    }
}
