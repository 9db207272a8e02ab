//! One drive's process-data image, laid out from its PDO mapping.
//!
//! A drive's outputs (RxPDO) and inputs (TxPDO) are its mapping's entries packed in order,
//! little endian, no padding (what an ESC maps with one FMMU per direction). [`DriveImage`]
//! computes the byte offset of every known CiA 402 object once at start-up;
//! [`DriveImage::encode_outputs`] and [`DriveImage::decode_inputs`] move
//! [`DriveOutputs`]/[`DriveInputs`] into and out of the bytes, allocation free.

use crate::objects;
use crate::pdo::PdoEntry;
use crate::table::DriveConfig;
use touchplan_ipc::{DriveInputs, DriveOutputs};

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pdo::PdoMapping;
    use crate::table::parse_drives;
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
    fn custom_mapping() {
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
    }
}
