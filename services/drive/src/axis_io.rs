//! The cyclic process data of one drive axis, main-device side: what the stage sends
//! ([`AxisOutputs`]) and what it reads ([`AxisInputs`]), in drive units (counts, counts/s,
//! 0.1 % of rated torque).
//!
//! The simulator's process-data protocol (`touchplan_ipc::DriveOutputs`/`DriveInputs`) carries
//! the same objects without the torque; the conversions drop or zero it.

use touchplan_ipc::{DriveInputs, DriveOutputs};

/// What the stage sends one axis each cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AxisOutputs {
    /// 0x6040.
    pub controlword: u16,
    /// 0x6060.
    pub mode: i8,
    /// 0x607A (counts).
    pub target_position: i32,
    /// 0x60FF (counts/s).
    pub target_velocity: i32,
    /// 0x6071 (0.1 % of rated torque).
    pub target_torque: i16,
}

/// What one axis answers each cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AxisInputs {
    /// 0x6041.
    pub statusword: u16,
    /// 0x6061.
    pub mode_display: i8,
    /// 0x6064 (counts).
    pub position_actual: i32,
    /// 0x606C (counts/s).
    pub velocity_actual: i32,
    /// 0x6077 (0.1 % of rated torque).
    pub torque_actual: i16,
    /// 0x603F.
    pub error_code: u16,
}

impl From<AxisOutputs> for DriveOutputs {
    fn from(o: AxisOutputs) -> Self {
        DriveOutputs {
            controlword: o.controlword,
            mode: o.mode,
            pad: 0,
            target_position: o.target_position,
            target_velocity: o.target_velocity,
        }
    }
}

impl From<DriveOutputs> for AxisOutputs {
    fn from(o: DriveOutputs) -> Self {
        AxisOutputs {
            controlword: o.controlword,
            mode: o.mode,
            target_position: o.target_position,
            target_velocity: o.target_velocity,
            target_torque: 0,
        }
    }
}

impl From<DriveInputs> for AxisInputs {
    fn from(d: DriveInputs) -> Self {
        AxisInputs {
            statusword: d.statusword,
            mode_display: d.mode_display,
            position_actual: d.position_actual,
            velocity_actual: d.velocity_actual,
            torque_actual: 0,
            error_code: d.error_code,
        }
    }
}

impl From<AxisInputs> for DriveInputs {
    fn from(d: AxisInputs) -> Self {
        DriveInputs {
            statusword: d.statusword,
            mode_display: d.mode_display,
            pad: 0,
            position_actual: d.position_actual,
            velocity_actual: d.velocity_actual,
            error_code: d.error_code,
            pad2: 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_keep_every_shared_field() {
        let o = AxisOutputs {
            controlword: 0x0F,
            mode: 8,
            target_position: -5,
            target_velocity: 7,
            target_torque: 300,
        };
        let back = AxisOutputs::from(DriveOutputs::from(o));
        assert_eq!(
            back,
            AxisOutputs {
                target_torque: 0,
                ..o
            }
        );
        let i = AxisInputs {
            statusword: 0x0237,
            mode_display: 9,
            position_actual: 1,
            velocity_actual: -2,
            torque_actual: 0,
            error_code: 0x8130,
        };
        assert_eq!(AxisInputs::from(DriveInputs::from(i)), i);
    }
}
