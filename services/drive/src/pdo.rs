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

/// Whether the stage writes a drive's PDO mapping and assignment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Assignment {
    /// The stage writes the mapping (0x16xx/0x1Axx) and the assignment (0x1C12/0x1C13) in
    /// PRE-OP.
    #[default]
    Configurable,
    /// The drive's mapping is fixed: the stage writes nothing, reads the assignment and the
    /// mapping back (where the drive has CoE) and refuses a drive whose mapping differs from
    /// the table's.
    Fixed,
}

/// The PDO mapping of one drive axis: the objects of its RxPDO (outputs, default 0x1600 + 0x10 *
/// axis) and TxPDO (inputs, default 0x1A00 + 0x10 * axis), in image order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PdoMapping {
    /// Configurable or fixed.
    pub assignment: Assignment,
    /// The RxPDO object.
    pub rx_pdo: u16,
    /// The TxPDO object.
    pub tx_pdo: u16,
    /// RxPDO (main device -> drive) entries.
    pub outputs: Vec<PdoEntry>,
    /// TxPDO (drive -> main device) entries.
    pub inputs: Vec<PdoEntry>,
}

/// `[drive.pdo]` as written (defaults resolved per axis by [`RawPdo::resolve`]).
#[derive(Debug, Clone, PartialEq, Eq, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawPdo {
    /// Configurable (default) or fixed.
    #[serde(default)]
    pub assignment: Assignment,
    /// RxPDO object (default 0x1600 + 0x10 * axis).
    pub rx_pdo: Option<u16>,
    /// TxPDO object (default 0x1A00 + 0x10 * axis).
    pub tx_pdo: Option<u16>,
    /// Outputs (default: the CiA 402 minimum set of the axis).
    pub outputs: Option<Vec<PdoEntry>>,
    /// Inputs (default: the CiA 402 minimum set of the axis).
    pub inputs: Option<Vec<PdoEntry>>,
}

impl RawPdo {
    /// The mapping of axis `axis`, defaults filled in.
    pub fn resolve(self, axis: u8) -> PdoMapping {
        let off = |v: Vec<PdoEntry>| {
            v.into_iter()
                .map(|e| PdoEntry::new(objects::of_axis(e.index, axis), e.subindex, e.bits))
                .collect()
        };
        PdoMapping {
            assignment: self.assignment,
            rx_pdo: self.rx_pdo.unwrap_or(0x1600 + 0x10 * u16::from(axis)),
            tx_pdo: self.tx_pdo.unwrap_or(0x1A00 + 0x10 * u16::from(axis)),
            outputs: self
                .outputs
                .unwrap_or_else(|| off(PdoMapping::default_outputs())),
            inputs: self
                .inputs
                .unwrap_or_else(|| off(PdoMapping::default_inputs())),
        }
    }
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
    /// The configurable default mapping of axis 0.
    fn default() -> Self {
        RawPdo::default().resolve(0)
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
        assert_eq!(
            (m.rx_pdo, m.tx_pdo, m.assignment),
            (0x1600, 0x1A00, Assignment::Configurable)
        );
        let a1 = RawPdo::default().resolve(1);
        assert_eq!((a1.rx_pdo, a1.tx_pdo), (0x1610, 0x1A10));
        assert_eq!(a1.outputs[0].index, 0x6840);
        assert_eq!(a1.inputs[1].index, 0x6864);
    }
}
