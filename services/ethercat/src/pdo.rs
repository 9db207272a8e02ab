//! The process-data image of the drives, laid out from the configured PDO mapping.
//!
//! Each drive's outputs (RxPDO 0x1600) and inputs (TxPDO 0x1A00) are the configured entries
//! packed in order, little endian, no padding (what an ESC maps with one FMMU per direction).
//! [`ImageLayout`] computes the byte offset of every known CiA 402 object per drive once at
//! start-up; [`ImageLayout::encode_outputs`] and [`ImageLayout::decode_inputs`] move
//! [`DriveOutputs`]/[`DriveInputs`] into and out of the bytes, allocation free.

use crate::config::{DriveConfig, PdoEntry, objects};
use touchplan_ipc::{DriveInputs, DriveOutputs, MAX_JOINTS};

/// At most this many entries per PDO.
pub const MAX_PDO_ENTRIES: usize = 16;

/// The bit size of an object the stage knows (sub-index 0), `None` for others.
pub fn known_bits(index: u16) -> Option<u8> {
    use objects::*;
    Some(match index {
        CONTROLWORD | STATUSWORD | ERROR_CODE => 16,
        MODE | MODE_DISPLAY => 8,
        POSITION_ACTUAL | VELOCITY_ACTUAL | TARGET_POSITION | TARGET_VELOCITY => 32,
        _ => return None,
    })
}

/// Where the known objects of one drive sit in its output and input images (byte offsets).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DriveImage {
    /// Output image size (bytes).
    pub output_len: usize,
    /// Input image size (bytes).
    pub input_len: usize,
    /// 0x6040.
    pub controlword: Option<usize>,
    /// 0x6060.
    pub mode: Option<usize>,
    /// 0x607A.
    pub target_position: Option<usize>,
    /// 0x60FF.
    pub target_velocity: Option<usize>,
    /// 0x6041.
    pub statusword: Option<usize>,
    /// 0x6061.
    pub mode_display: Option<usize>,
    /// 0x6064.
    pub position_actual: Option<usize>,
    /// 0x606C.
    pub velocity_actual: Option<usize>,
    /// 0x603F.
    pub error_code: Option<usize>,
}

fn offsets(entries: &[PdoEntry], mut f: impl FnMut(u16, usize)) -> usize {
    let mut at = 0;
    for e in entries {
        if e.subindex == 0 {
            f(e.index, at);
        }
        at += usize::from(e.bits) / 8;
    }
    at
}

impl DriveImage {
    /// The layout of one drive's mapping.
    pub fn new(d: &DriveConfig) -> Self {
        use objects::*;
        let mut img = Self::default();
        img.output_len = offsets(&d.pdo.outputs, |index, at| match index {
            CONTROLWORD => img.controlword = Some(at),
            MODE => img.mode = Some(at),
            TARGET_POSITION => img.target_position = Some(at),
            TARGET_VELOCITY => img.target_velocity = Some(at),
            _ => {}
        });
        img.input_len = offsets(&d.pdo.inputs, |index, at| match index {
            STATUSWORD => img.statusword = Some(at),
            MODE_DISPLAY => img.mode_display = Some(at),
            POSITION_ACTUAL => img.position_actual = Some(at),
            VELOCITY_ACTUAL => img.velocity_actual = Some(at),
            ERROR_CODE => img.error_code = Some(at),
            _ => {}
        });
        img
    }

    /// Writes `o` into this drive's output image `buf` (little endian); unmapped objects are
    /// skipped, bytes of unknown objects are zeroed. A short buffer writes nothing past its end.
    pub fn encode_outputs(&self, o: &DriveOutputs, buf: &mut [u8]) {
        let len = self.output_len.min(buf.len());
        buf[..len].fill(0);
        put(buf, self.controlword, &o.controlword.to_le_bytes());
        put(buf, self.mode, &o.mode.to_le_bytes());
        put(buf, self.target_position, &o.target_position.to_le_bytes());
        put(buf, self.target_velocity, &o.target_velocity.to_le_bytes());
    }

    /// Reads this drive's input image `buf` into `d`; unmapped objects read as 0.
    pub fn decode_inputs(&self, buf: &[u8], d: &mut DriveInputs) {
        *d = DriveInputs {
            statusword: u16::from_le_bytes(get(buf, self.statusword)),
            mode_display: i8::from_le_bytes(get(buf, self.mode_display)),
            pad: 0,
            position_actual: i32::from_le_bytes(get(buf, self.position_actual)),
            velocity_actual: i32::from_le_bytes(get(buf, self.velocity_actual)),
            error_code: u16::from_le_bytes(get(buf, self.error_code)),
            pad2: 0,
        };
    }
}

fn put(buf: &mut [u8], at: Option<usize>, bytes: &[u8]) {
    if let Some(at) = at
        && let Some(dst) = buf.get_mut(at..at + bytes.len())
    {
        dst.copy_from_slice(bytes);
    }
}

fn get<const N: usize>(buf: &[u8], at: Option<usize>) -> [u8; N] {
    let mut out = [0u8; N];
    if let Some(at) = at
        && let Some(src) = buf.get(at..at + N)
    {
        out.copy_from_slice(src);
    }
    out
}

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

/// A value written to a SubDevice during PRE-OP.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoValue {
    /// u8.
    U8(u8),
    /// u16.
    U16(u16),
    /// u32.
    U32(u32),
    /// i8.
    I8(i8),
    /// i16.
    I16(i16),
}

/// One write of the PRE-OP configuration of a drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StartupWrite {
    /// A CoE SDO download.
    Sdo {
        /// Object index.
        index: u16,
        /// Sub-index.
        subindex: u8,
        /// Value.
        value: SdoValue,
    },
    /// An ESC register write (16 bit).
    Register {
        /// Register address.
        address: u16,
        /// Value.
        value: u16,
    },
}

/// ESC register: watchdog divider (units of 40 ns, +2).
pub const REG_WATCHDOG_DIVIDER: u16 = 0x0400;
/// ESC register: SyncManager (process data) watchdog time, in divider units.
pub const REG_SM_WATCHDOG_TIME: u16 = 0x0420;
/// The divider value for 100 us units: (2498 + 2) * 40 ns.
pub const WATCHDOG_DIVIDER_100US: u16 = 2498;

/// The writes of a drive's PRE-OP configuration, in order: SM assignments cleared, the RxPDO
/// 0x1600 and TxPDO 0x1A00 mappings (count 0, entries, count), the SM2/SM3 assignments
/// 0x1C12/0x1C13, the mode of operation 0x6060, the abort connection option 0x6007, and
/// the ESC's SyncManager watchdog (divider 0x0400 = 100 us units, time 0x0420).
pub fn preop_writes(d: &DriveConfig, mode: i8) -> Vec<StartupWrite> {
    use SdoValue::*;
    let sdo = |index, subindex, value| StartupWrite::Sdo {
        index,
        subindex,
        value,
    };
    let mut w = vec![sdo(0x1C12, 0, U8(0)), sdo(0x1C13, 0, U8(0))];
    for (pdo, entries) in [(0x1600u16, &d.pdo.outputs), (0x1A00, &d.pdo.inputs)] {
        w.push(sdo(pdo, 0, U8(0)));
        for (i, e) in entries.iter().enumerate() {
            w.push(sdo(pdo, i as u8 + 1, U32(e.mapping_value())));
        }
        w.push(sdo(pdo, 0, U8(entries.len() as u8)));
    }
    w.extend([
        sdo(0x1C12, 1, U16(0x1600)),
        sdo(0x1C12, 0, U8(1)),
        sdo(0x1C13, 1, U16(0x1A00)),
        sdo(0x1C13, 0, U8(1)),
        sdo(objects::MODE, 0, I8(mode)),
        sdo(
            objects::ABORT_CONNECTION_OPTION,
            0,
            I16(d.abort_connection_option),
        ),
        StartupWrite::Register {
            address: REG_WATCHDOG_DIVIDER,
            value: WATCHDOG_DIVIDER_100US,
        },
        StartupWrite::Register {
            address: REG_SM_WATCHDOG_TIME,
            value: (d.sm_watchdog_ms * 10.0).round().clamp(1.0, 65535.0) as u16,
        },
    ]);
    w
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{PdoMapping, parse_drives};
    use std::path::Path;

    fn drive() -> DriveConfig {
        let text = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/ethercat/drives.toml"),
        )
        .expect("drives");
        parse_drives(Path::new("drives.toml"), &text).expect("parse")[0].clone()
    }

    #[test]
    fn default_layout() {
        let img = DriveImage::new(&drive());
        assert_eq!(img.output_len, 11);
        assert_eq!(img.input_len, 11);
        assert_eq!(
            (
                img.controlword,
                img.target_velocity,
                img.target_position,
                img.mode
            ),
            (Some(0), Some(2), Some(6), Some(10))
        );
        assert_eq!(
            (
                img.statusword,
                img.position_actual,
                img.velocity_actual,
                img.mode_display
            ),
            (Some(0), Some(2), Some(6), Some(10))
        );
        assert_eq!(img.error_code, None);
    }

    #[test]
    fn encode_decode_known_bytes() {
        let img = DriveImage::new(&drive());
        let o = DriveOutputs {
            controlword: 0x000F,
            mode: 9,
            pad: 0,
            target_position: -2,
            target_velocity: 0x0102_0304,
        };
        let mut buf = [0xAAu8; 12];
        img.encode_outputs(&o, &mut buf);
        assert_eq!(
            buf,
            [
                0x0F, 0x00, 0x04, 0x03, 0x02, 0x01, 0xFE, 0xFF, 0xFF, 0xFF, 9, 0xAA
            ]
        );
        let inp = [0x37, 0x02, 0x10, 0, 0, 0, 0xF0, 0xFF, 0xFF, 0xFF, 9];
        let mut d = DriveInputs::default();
        img.decode_inputs(&inp, &mut d);
        assert_eq!(d.statusword, 0x0237);
        assert_eq!(d.position_actual, 16);
        assert_eq!(d.velocity_actual, -16);
        assert_eq!(d.mode_display, 9);
        // a short buffer reads zeros, never panics
        img.decode_inputs(&inp[..3], &mut d);
        assert_eq!((d.statusword, d.position_actual), (0x0237, 0));
    }

    #[test]
    fn custom_mapping_and_working_counter() {
        let mut d = drive();
        d.pdo = PdoMapping {
            outputs: vec![
                PdoEntry::new(0x6040, 0, 16),
                PdoEntry::new(0x2000, 1, 32), // vendor object: zeroed
                PdoEntry::new(0x6060, 0, 8),
            ],
            inputs: vec![PdoEntry::new(0x6041, 0, 16), PdoEntry::new(0x603F, 0, 16)],
        };
        let img = DriveImage::new(&d);
        assert_eq!((img.output_len, img.input_len), (7, 4));
        assert_eq!((img.mode, img.target_velocity), (Some(6), None));
        assert_eq!(img.error_code, Some(2));
        let layout = ImageLayout::new(&[drive(), d.clone(), drive()]);
        assert_eq!(layout.expected_working_counter(), 9);
        assert_eq!(layout.output_bytes(), 29);
        let mut only_out = d;
        only_out.pdo.inputs.clear();
        assert_eq!(ImageLayout::new(&[only_out]).expected_working_counter(), 2);
    }

    #[test]
    fn preop_write_list() {
        let d = drive();
        let w = preop_writes(&d, 9);
        use SdoValue::*;
        let s = |index, subindex, value| StartupWrite::Sdo {
            index,
            subindex,
            value,
        };
        assert_eq!(w[0], s(0x1C12, 0, U8(0)));
        assert_eq!(w[2], s(0x1600, 0, U8(0)));
        assert_eq!(w[3], s(0x1600, 1, U32(0x6040_0010)));
        assert_eq!(w[4], s(0x1600, 2, U32(0x60FF_0020)));
        assert_eq!(w[6], s(0x1600, 4, U32(0x6060_0008)));
        assert_eq!(w[7], s(0x1600, 0, U8(4)));
        assert_eq!(w[9], s(0x1A00, 1, U32(0x6041_0010)));
        assert_eq!(w[13], s(0x1A00, 0, U8(4)));
        assert!(w.contains(&s(0x1C12, 1, U16(0x1600))));
        assert!(w.contains(&s(0x1C13, 1, U16(0x1A00))));
        assert!(w.contains(&s(0x6060, 0, I8(9))));
        assert!(w.contains(&s(0x6007, 0, I16(3))));
        assert_eq!(
            w[w.len() - 1],
            StartupWrite::Register {
                address: 0x0420,
                value: 1000
            }
        );
        // assignment comes after the mappings
        let assign = w
            .iter()
            .position(|x| *x == s(0x1C12, 0, U8(1)))
            .expect("assign");
        assert!(assign > 13);
    }
}
