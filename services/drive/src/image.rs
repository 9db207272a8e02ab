//! One drive axis's process-data image, laid out from its PDO mapping.
//!
//! An axis's outputs (RxPDO) and inputs (TxPDO) are its mapping's entries packed in order,
//! little endian, no padding (what an ESC maps with one FMMU per direction; the axes of a
//! multi-axis drive follow each other in the order of the assignment). [`DriveImage`] computes
//! the byte offset of every known CiA 402 object once at start-up (an axis's objects at
//! `0x6000 + 0x800 * axis`); [`DriveImage::encode_outputs`] and [`DriveImage::decode_inputs`]
//! move [`AxisOutputs`]/[`AxisInputs`] into and out of the bytes, allocation free.

use crate::axis_io::{AxisInputs, AxisOutputs};
use crate::objects;
use crate::pdo::PdoEntry;
use crate::table::DriveConfig;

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
    /// 0x6071.
    pub target_torque: Option<usize>,
    /// 0x6077.
    pub torque_actual: Option<usize>,
}

fn offsets(entries: &[PdoEntry], axis: u8, mut f: impl FnMut(u16, usize)) -> usize {
    let mut at = 0;
    for e in entries {
        if e.subindex == 0
            && let Some(rel) = objects::axis_relative(e.index, axis)
        {
            f(rel, at);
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
        img.output_len = offsets(&d.pdo.outputs, d.axis, |index, at| match index {
            CONTROLWORD => img.controlword = Some(at),
            MODE => img.mode = Some(at),
            TARGET_POSITION => img.target_position = Some(at),
            TARGET_VELOCITY => img.target_velocity = Some(at),
            TARGET_TORQUE => img.target_torque = Some(at),
            _ => {}
        });
        img.input_len = offsets(&d.pdo.inputs, d.axis, |index, at| match index {
            STATUSWORD => img.statusword = Some(at),
            MODE_DISPLAY => img.mode_display = Some(at),
            POSITION_ACTUAL => img.position_actual = Some(at),
            VELOCITY_ACTUAL => img.velocity_actual = Some(at),
            ERROR_CODE => img.error_code = Some(at),
            TORQUE_ACTUAL => img.torque_actual = Some(at),
            _ => {}
        });
        img
    }

    /// Writes `o` into this drive's output image `buf` (little endian); unmapped objects are
    /// skipped, bytes of unknown objects are zeroed. A short buffer writes nothing past its end.
    pub fn encode_outputs(&self, o: &AxisOutputs, buf: &mut [u8]) {
        let len = self.output_len.min(buf.len());
        buf[..len].fill(0);
        put(buf, self.controlword, &o.controlword.to_le_bytes());
        put(buf, self.mode, &o.mode.to_le_bytes());
        put(buf, self.target_position, &o.target_position.to_le_bytes());
        put(buf, self.target_velocity, &o.target_velocity.to_le_bytes());
        put(buf, self.target_torque, &o.target_torque.to_le_bytes());
    }

    /// Reads this drive's input image `buf` into `d`; unmapped objects read as 0.
    pub fn decode_inputs(&self, buf: &[u8], d: &mut AxisInputs) {
        *d = AxisInputs {
            statusword: u16::from_le_bytes(get(buf, self.statusword)),
            mode_display: i8::from_le_bytes(get(buf, self.mode_display)),
            position_actual: i32::from_le_bytes(get(buf, self.position_actual)),
            velocity_actual: i32::from_le_bytes(get(buf, self.velocity_actual)),
            torque_actual: i16::from_le_bytes(get(buf, self.torque_actual)),
            error_code: u16::from_le_bytes(get(buf, self.error_code)),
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
        let o = AxisOutputs {
            controlword: 0x000F,
            mode: 9,
            target_position: -2,
            target_velocity: 0x0102_0304,
            target_torque: 0,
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
        let mut d = AxisInputs::default();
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
            assignment: crate::pdo::Assignment::Configurable,
            rx_pdo: 0x1600,
            tx_pdo: 0x1A00,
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

    #[test]
    fn a_second_axis_finds_its_objects_at_the_offset() {
        let text = r#"
[[drive]]
joint = "a"
bus_position = 0
counts_per_unit = 1.0
subdevice = { position = 0 }
[[drive]]
joint = "b"
bus_position = 1
axis = 1
counts_per_unit = 1.0
subdevice = { position = 0 }
[drive.pdo]
outputs = [ { index = 0x6840, bits = 16 }, { index = 0x6871, bits = 16 }, { index = 0x6860, bits = 8 } ]
inputs = [ { index = 0x6841, bits = 16 }, { index = 0x6864, bits = 32 }, { index = 0x6877, bits = 16 } ]
"#;
        let d = parse_drives(Path::new("d.toml"), text).expect("two axes");
        let img = DriveImage::new(&d[1]);
        assert_eq!(
            (img.controlword, img.target_torque, img.mode),
            (Some(0), Some(2), Some(4))
        );
        assert_eq!(img.torque_actual, Some(6));
        let mut buf = [0u8; 5];
        img.encode_outputs(
            &AxisOutputs {
                controlword: 0x0F,
                mode: 10,
                target_torque: -100,
                ..Default::default()
            },
            &mut buf,
        );
        assert_eq!(buf, [0x0F, 0, 0x9C, 0xFF, 10]);
        // the default mapping of axis 1 is offset too
        assert_eq!(d[0].pdo.outputs[0].index, 0x6040);
        assert_eq!(DriveImage::new(&d[0]).output_len, 11);
    }
}
