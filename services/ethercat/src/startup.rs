//! A drive's PRE-OP configuration: the SDO downloads and ESC register writes the stage makes
//! before SAFE-OP, from the drive table, explicitly, never trusting the drive's defaults.

use touchplan_drive::{DriveConfig, objects};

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
