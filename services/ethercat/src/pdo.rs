//! The process-data image of all drives, in bus order: each drive's part laid out from its PDO
//! mapping by the drive contract's [`DriveImage`], and the working counter one LRW over them
//! must return.

use touchplan_drive::{DriveConfig, DriveImage};
use touchplan_ipc::MAX_JOINTS;

/// The layout of every drive's image, in bus order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ImageLayout {
    drives: [DriveImage; MAX_JOINTS],
    n: usize,
}

impl ImageLayout {
    /// The layout of the drive table (at most [`MAX_JOINTS`] drives are used).
    pub fn new(drives: &[DriveConfig]) -> Self {
        let mut out = [DriveImage::default(); MAX_JOINTS];
        let n = drives.len().min(MAX_JOINTS);
        for (o, d) in out.iter_mut().zip(drives) {
            *o = DriveImage::new(d);
        }
        Self { drives: out, n }
    }

    /// Number of drives.
    pub fn len(&self) -> usize {
        self.n
    }

    /// No drives.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Drive `i`'s layout.
    pub fn drive(&self, i: usize) -> &DriveImage {
        &self.drives[i]
    }

    /// The working counter of one LRW over all drives: +1 per drive with inputs (read), +2 per
    /// drive with outputs (written).
    pub fn expected_working_counter(&self) -> u16 {
        self.drives[..self.n]
            .iter()
            .map(|d| u16::from(d.input_len > 0) + 2 * u16::from(d.output_len > 0))
            .sum()
    }

    /// Total output bytes.
    pub fn output_bytes(&self) -> usize {
        self.drives[..self.n].iter().map(|d| d.output_len).sum()
    }

    /// Total input bytes.
    pub fn input_bytes(&self) -> usize {
        self.drives[..self.n].iter().map(|d| d.input_len).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;
    use touchplan_drive::{PdoEntry, PdoMapping, parse_drives};

    fn drive() -> DriveConfig {
        let text = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/ethercat/drives.toml"),
        )
        .expect("drives");
        parse_drives(Path::new("drives.toml"), &text).expect("parse")[0].clone()
    }

    #[test]
    fn custom_mapping_and_working_counter() {
        let mut d = drive();
        d.pdo = PdoMapping {
            assignment: touchplan_drive::Assignment::Configurable,
            rx_pdo: 0x1600,
            tx_pdo: 0x1A00,
            outputs: vec![
                PdoEntry::new(0x6040, 0, 16),
                PdoEntry::new(0x2000, 1, 32), // vendor object: zeroed
                PdoEntry::new(0x6060, 0, 8),
            ],
            inputs: vec![PdoEntry::new(0x6041, 0, 16), PdoEntry::new(0x603F, 0, 16)],
        };
        let layout = ImageLayout::new(&[drive(), d.clone(), drive()]);
        assert_eq!(layout.expected_working_counter(), 9);
        assert_eq!(layout.output_bytes(), 29);
        assert_eq!(layout.input_bytes(), 26);
        assert_eq!(layout.drive(1).output_len, 7);
        let mut only_out = d;
        only_out.pdo.inputs.clear();
        assert_eq!(ImageLayout::new(&[only_out]).expected_working_counter(), 2);
    }
}
