//! The application behind an ESC's process data: what a SubDevice does with the outputs the
//! main device wrote into its output SyncManager, and what it puts into its input SyncManager.
//!
//! - a drive: the outputs are unpacked into the object dictionary by the assigned RxPDO
//!   mapping (0x1C12 -> 0x16xx), every axis steps with its objects, and the inputs are packed
//!   from the dictionary by the TxPDO mapping (0x1C13 -> 0x1Axx);
//! - an I/O terminal: its inputs are its outputs, inverted (so a test sees them round trip);
//! - a coupler: nothing.
//!
//! Outside OP the outputs are not applied: the axes step with controlword 0 (disable voltage).

use crate::axis::{Axis, Command};
use crate::device::{DeviceSpec, Kind};
use crate::od::Od;
use crate::pdo::{self, obj};
use crate::regs::al;

/// The application of one SubDevice.
#[derive(Debug, Clone)]
pub enum App {
    /// Nothing behind the ESC.
    None,
    /// An I/O terminal.
    Io {
        /// The last outputs.
        outputs: Vec<u8>,
    },
    /// A drive.
    Drive {
        /// The axes.
        axes: Vec<Axis>,
        /// Host time of the last step (ns).
        last_ns: u64,
    },
}

impl App {
    /// The application of `spec`.
    pub fn new(spec: &DeviceSpec) -> Self {
        match spec.kind {
            Kind::Coupler => App::None,
            Kind::Io => App::Io {
                outputs: vec![0; usize::from(spec.io_bytes)],
            },
            Kind::Drive => App::Drive {
                axes: (0..spec.axes).map(|_| Axis::new(spec.physics)).collect(),
                last_ns: 0,
            },
        }
    }

    /// The axes of a drive (empty otherwise).
    pub fn axes(&self) -> &[Axis] {
        match self {
            App::Drive { axes, .. } => axes,
            _ => &[],
        }
    }

    /// The axes, mutable.
    pub fn axes_mut(&mut self) -> &mut [Axis] {
        match self {
            App::Drive { axes, .. } => axes,
            _ => &mut [],
        }
    }

    /// New outputs `out` arrived at host time `now` in AL state `state`; returns the inputs to
    /// put into the input SyncManager (`input_len` bytes).
    pub fn outputs(
        &mut self,
        od: &mut Od,
        out: &[u8],
        state: u8,
        now: u64,
        input_len: usize,
    ) -> Vec<u8> {
        match self {
            App::None => vec![0; input_len],
            App::Io { outputs } => {
                let n = outputs.len().min(out.len());
                if state == al::OP {
                    outputs[..n].copy_from_slice(&out[..n]);
                }
                let mut inputs: Vec<u8> = outputs.iter().map(|b| !b).collect();
                inputs.resize(input_len, 0);
                inputs
            }
            App::Drive { axes, last_ns } => {
                let mut at = 0;
                for e in od.assigned(0x1C12) {
                    let len = usize::from(e.bits) / 8;
                    if let Some(bytes) = out.get(at..at + len)
                        && e.index != 0
                    {
                        od.set(e.index, e.subindex, bytes);
                    }
                    at += len;
                }
                let dt = if *last_ns == 0 {
                    0.001
                } else {
                    (now.saturating_sub(*last_ns) as f64 * 1e-9).min(0.01)
                };
                *last_ns = now;
                step_axes(axes, od, state, dt);
                pack_inputs(od, input_len)
            }
        }
    }

    /// The inputs as they are now (without new outputs): for the input SyncManager on entering
    /// SAFE-OP.
    pub fn current_inputs(&mut self, od: &mut Od, input_len: usize) -> Vec<u8> {
        match self {
            App::None => vec![0; input_len],
            App::Io { outputs } => {
                let mut inputs: Vec<u8> = outputs.iter().map(|b| !b).collect();
                inputs.resize(input_len, 0);
                inputs
            }
            App::Drive { axes, .. } => {
                for (a, axis) in axes.iter().enumerate() {
                    write_feedback(od, a as u8, axis);
                }
                pack_inputs(od, input_len)
            }
        }
    }
}

fn write_feedback(od: &mut Od, a: u8, axis: &Axis) {
    let o = pdo::axis_offset(a);
    let f = axis.feedback();
    od.set(obj::STATUSWORD + o, 0, &f.statusword.to_le_bytes());
    od.set(obj::MODE_DISPLAY + o, 0, &f.mode_display.to_le_bytes());
    od.set(
        obj::POSITION_ACTUAL + o,
        0,
        &f.position_actual.to_le_bytes(),
    );
    od.set(
        obj::VELOCITY_ACTUAL + o,
        0,
        &f.velocity_actual.to_le_bytes(),
    );
    od.set(obj::TORQUE_ACTUAL + o, 0, &f.torque_actual.to_le_bytes());
    od.set(obj::ERROR_CODE + o, 0, &f.error_code.to_le_bytes());
}

fn step_axes(axes: &mut [Axis], od: &mut Od, state: u8, dt: f64) {
    for (a, axis) in axes.iter_mut().enumerate() {
        let o = pdo::axis_offset(a as u8);
        let mut c = Command {
            controlword: od.uint(obj::CONTROLWORD + o, 0) as u16,
            mode: od.int(obj::MODE + o, 0) as i8,
            target_position: od.int(obj::TARGET_POSITION + o, 0),
            target_velocity: od.int(obj::TARGET_VELOCITY + o, 0),
            target_torque: od.int(obj::TARGET_TORQUE + o, 0) as i16,
        };
        if state != al::OP {
            c.controlword = 0;
        }
        axis.quick_stop_option = od.int(obj::QUICK_STOP_OPTION + o, 0) as i16;
        if od.has_object(obj::ABORT_CONNECTION + o) {
            axis.abort_option = od.int(obj::ABORT_CONNECTION + o, 0) as i16;
        }
        axis.step(&c, dt);
        write_feedback(od, a as u8, axis);
    }
}

fn pack_inputs(od: &Od, input_len: usize) -> Vec<u8> {
    let mut inputs = Vec::with_capacity(input_len);
    for e in od.assigned(0x1C13) {
        let len = usize::from(e.bits) / 8;
        match od.get(e.index, e.subindex) {
            Some(v) if v.bytes.len() == len => inputs.extend_from_slice(&v.bytes),
            _ => inputs.extend(std::iter::repeat_n(0, len)),
        }
    }
    inputs.resize(input_len, 0);
    inputs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_drive_unpacks_outputs_and_packs_inputs_by_its_mapping() {
        let spec = DeviceSpec::drive("d");
        let mut od = Od::new(&spec);
        let mut app = App::new(&spec);
        let inputs = od.assigned_bytes(0x1C13);
        // default RxPDO: cw, target position, target velocity, target torque, mode
        let frame = |cw: u16| {
            let mut b = cw.to_le_bytes().to_vec();
            b.extend_from_slice(&0i32.to_le_bytes());
            b.extend_from_slice(&2000i32.to_le_bytes());
            b.extend_from_slice(&0i16.to_le_bytes());
            b.push(9);
            b
        };
        let mut t = 1_000_000;
        let mut last = vec![];
        for cw in [0x00, 0x06, 0x07, 0x0F, 0x0F] {
            last = app.outputs(&mut od, &frame(cw), al::OP, t, inputs);
            t += 1_000_000;
        }
        let sw = u16::from_le_bytes([last[0], last[1]]);
        assert_eq!(sw & 0x6F, 0x27, "{sw:#x}");
        assert_eq!(last[12], 9, "mode display");
        let v = i32::from_le_bytes([last[6], last[7], last[8], last[9]]);
        assert!(v > 0 && v <= 2000, "{v}");
        // outside OP the outputs are not applied
        let out = app.outputs(&mut od, &frame(0x0F), al::SAFE_OP, t, inputs);
        assert_eq!(u16::from_le_bytes([out[0], out[1]]) & 0x4F, 0x40);
    }

    #[test]
    fn an_io_terminal_echoes_inverted() {
        let spec = DeviceSpec::io("io", 2);
        let mut od = Od::new(&spec);
        let mut app = App::new(&spec);
        assert_eq!(
            app.outputs(&mut od, &[0x0F, 0x00], al::OP, 1, 2),
            vec![0xF0, 0xFF]
        );
    }
}
