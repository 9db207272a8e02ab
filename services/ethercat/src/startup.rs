//! A drive's PRE-OP configuration: the SDO downloads and ESC register writes the stage makes
//! before SAFE-OP, from the drive table, explicitly, never trusting the drive's defaults.

use touchplan_drive::{Assignment, DriveConfig, objects};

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

impl std::fmt::Display for StartupWrite {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StartupWrite::Sdo {
                index,
                subindex,
                value,
            } => write!(f, "SDO {index:#06x}:{subindex} = {value:?}"),
            StartupWrite::Register { address, value } => {
                write!(f, "register {address:#06x} = {value:#06x}")
            }
        }
    }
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

/// The writes of one SubDevice's PRE-OP configuration, for its drive axes `axes` (sorted by
/// axis), in order:
///
/// 1. configurable PDOs: the assignments 0x1C12/0x1C13 cleared, every axis's RxPDO and TxPDO
///    mapping (count 0, entries, count), the assignments written (the axes in order); a fixed
///    assignment writes none of these;
/// 2. per axis: the mode of operation 0x6060, the abort connection option 0x6007 only where
///    the table gives one, the table's further SDOs;
/// 3. with DC: the sync mode 2 (DC SYNC0) and the cycle time in 0x1C32/0x1C33 (unless
///    `sync_objects = false`);
/// 4. the ESC's SyncManager watchdog (divider 0x0400 = 100 us units, time 0x0420: the smallest
///    `sm_watchdog_ms` of the axes).
///
/// The SYNC0 registers (0x0981, 0x0990, 0x09A0) need the reference clock's time and are
/// written at bring-up.
pub fn preop_writes(axes: &[&DriveConfig], mode: i8, cycle_ns: u32) -> Vec<StartupWrite> {
    use SdoValue::*;
    let sdo = |index, subindex, value| StartupWrite::Sdo {
        index,
        subindex,
        value,
    };
    let mut w = Vec::new();
    let Some(first) = axes.first() else {
        return w;
    };
    if first.pdo.assignment == Assignment::Configurable {
        w.extend([
            sdo(objects::SM2_ASSIGNMENT, 0, U8(0)),
            sdo(objects::SM3_ASSIGNMENT, 0, U8(0)),
        ]);
        for d in axes {
            for (pdo, entries) in [
                (d.pdo.rx_pdo, &d.pdo.outputs),
                (d.pdo.tx_pdo, &d.pdo.inputs),
            ] {
                w.push(sdo(pdo, 0, U8(0)));
                for (i, e) in entries.iter().enumerate() {
                    w.push(sdo(pdo, i as u8 + 1, U32(e.mapping_value())));
                }
                w.push(sdo(pdo, 0, U8(entries.len() as u8)));
            }
        }
        for (sm, rx) in [
            (objects::SM2_ASSIGNMENT, true),
            (objects::SM3_ASSIGNMENT, false),
        ] {
            for (i, d) in axes.iter().enumerate() {
                let p = if rx { d.pdo.rx_pdo } else { d.pdo.tx_pdo };
                w.push(sdo(sm, i as u8 + 1, U16(p)));
            }
            w.push(sdo(sm, 0, U8(axes.len() as u8)));
        }
    }
    for d in axes {
        w.push(sdo(objects::of_axis(objects::MODE, d.axis), 0, I8(mode)));
        if let Some(a) = d.abort_connection_option {
            w.push(sdo(
                objects::of_axis(objects::ABORT_CONNECTION_OPTION, d.axis),
                0,
                I16(a),
            ));
        }
        for s in &d.sdo {
            let v = match s.bits {
                8 => U8(s.value as u8),
                16 => U16(s.value as u16),
                _ => U32(s.value as u32),
            };
            w.push(sdo(s.index, s.subindex, v));
        }
    }
    if let Some(dc) = first.dc
        && dc.sync0
        && dc.sync_objects
    {
        for sm in [objects::SM2_SYNC, objects::SM3_SYNC] {
            w.push(sdo(sm, 1, U16(objects::SYNC_MODE_DC_SYNC0)));
            w.push(sdo(sm, 2, U32(cycle_ns)));
        }
    }
    let watchdog = axes
        .iter()
        .map(|d| d.sm_watchdog_ms)
        .fold(f64::INFINITY, f64::min);
    w.extend([
        StartupWrite::Register {
            address: REG_WATCHDOG_DIVIDER,
            value: WATCHDOG_DIVIDER_100US,
        },
        StartupWrite::Register {
            address: REG_SM_WATCHDOG_TIME,
            value: (watchdog * 10.0).round().clamp(1.0, 65535.0) as u16,
        },
    ]);
    w
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;
    use touchplan_drive::parse_drives;

    fn drive() -> DriveConfig {
        let text = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/ethercat/drives.toml"),
        )
        .expect("drives");
        parse_drives(Path::new("drives.toml"), &text).expect("parse")[0].clone()
    }

    #[test]
    fn preop_write_list() {
        let d = drive();
        let w = preop_writes(&[&d], 9, 1_000_000);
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
        // 0x6007 only where the table gives it; nothing of the PDOs for a fixed drive
        let mut bare = d.clone();
        bare.abort_connection_option = None;
        bare.pdo.assignment = touchplan_drive::Assignment::Fixed;
        let w = preop_writes(&[&bare], 8, 1_000_000);
        assert_eq!(w[0], s(0x6060, 0, I8(8)));
        assert_eq!(w.len(), 3, "mode and the two watchdog registers: {w:?}");
    }

    #[test]
    fn two_axes_and_dc() {
        let text = r#"
[[drive]]
joint = "a"
bus_position = 0
counts_per_unit = 1.0
subdevice = { position = 0 }
abort_connection_option = 1
dc = { shift_ns = 100 }
[[drive]]
joint = "b"
bus_position = 1
axis = 1
counts_per_unit = 1.0
subdevice = { position = 0 }
sm_watchdog_ms = 20.0
dc = { shift_ns = 100 }
[[drive.sdo]]
index = 0x2010
subindex = 3
bits = 16
value = -2
"#;
        let d = parse_drives(Path::new("t"), text).expect("two axes");
        let w = preop_writes(&[&d[0], &d[1]], 9, 500_000);
        use SdoValue::*;
        let s = |index, subindex, value| StartupWrite::Sdo {
            index,
            subindex,
            value,
        };
        let at = |x: StartupWrite| {
            w.iter()
                .position(|y| *y == x)
                .unwrap_or_else(|| panic!("{x} missing: {w:?}"))
        };
        assert!(at(s(0x1610, 1, U32(0x6840_0010))) > at(s(0x1600, 0, U8(4))));
        assert!(at(s(0x1C12, 2, U16(0x1610))) > at(s(0x1C12, 1, U16(0x1600))));
        assert!(at(s(0x1C13, 0, U8(2))) > at(s(0x1C13, 2, U16(0x1A10))));
        at(s(0x6860, 0, I8(9)));
        at(s(0x6007, 0, I16(1)));
        assert!(
            !w.contains(&s(0x6807, 0, I16(1))),
            "axis 1 has no 0x6007 in the table"
        );
        at(s(0x2010, 3, U16(0xFFFE)));
        at(s(0x1C32, 1, U16(2)));
        at(s(0x1C33, 2, U32(500_000)));
        assert_eq!(
            w[w.len() - 1],
            StartupWrite::Register {
                address: 0x0420,
                value: 200
            }
        );
    }
}
