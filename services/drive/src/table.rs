//! The drive table (`config/ethercat/drives.toml`): one `[[drive]]` per drive, read by the
//! ethercat stage and by the simulator through [`load_drives`], so both sides agree.
//!
//! ```
//! let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
//! let drives = touchplan_drive::load_drives(
//!     std::path::Path::new(root).join("config/ethercat/drives.toml")).unwrap();
//! assert_eq!(drives.len(), 9);
//! assert_eq!(drives[2].sign, -1);
//! ```

use crate::error::{ConfigError, invalid, parse, read};
use crate::objects;
use crate::pdo::PdoMapping;
use serde::Deserialize;
use std::path::Path;
use touchplan_ipc::MAX_JOINTS;

/// One drive of the drive table (`[[drive]]` in `drives.toml`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveConfig {
    /// URDF joint name.
    pub joint: String,
    /// 0-based position on the bus (index in the process data arrays).
    pub bus_position: u16,
    /// Encoder counts per m or rad; velocities are in counts/s with the same factor.
    pub counts_per_unit: f64,
    /// +1 or -1.
    #[serde(default = "default_sign")]
    pub sign: i8,
    /// Joint position at zero counts (m or rad).
    #[serde(default)]
    pub offset: f64,
    /// SyncManager watchdog time (ms), written in PRE-OP.
    #[serde(default = "default_watchdog")]
    pub sm_watchdog_ms: f64,
    /// 0x6007 abort connection option code (0 none, 1 fault, 2 disable voltage, 3 quick stop).
    #[serde(default = "default_abort")]
    pub abort_connection_option: i16,
    /// PDO mapping (default: the CiA 402 minimum set, see [`PdoMapping`]).
    #[serde(default)]
    pub pdo: PdoMapping,
}

fn default_sign() -> i8 {
    1
}
fn default_watchdog() -> f64 {
    100.0
}
fn default_abort() -> i16 {
    3
}

impl DriveConfig {
    /// The scaling of this drive.
    pub fn scaling(&self) -> crate::scaling::Scaling {
        crate::scaling::Scaling::new(self.counts_per_unit, self.sign, self.offset)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DriveFile {
    drive: Vec<DriveConfig>,
}

/// Loads and validates a drive table (`drives.toml`): the function the simulator uses.
/// The drives are returned sorted by bus position, which must be 0..n without gaps.
pub fn load_drives(path: impl AsRef<Path>) -> Result<Vec<DriveConfig>, ConfigError> {
    let path = path.as_ref();
    parse_drives(path, &read(path)?)
}

/// [`load_drives`] from a string (`path` is only used in errors).
pub fn parse_drives(path: &Path, text: &str) -> Result<Vec<DriveConfig>, ConfigError> {
    let file: DriveFile = parse(path, text)?;
    let mut drives = file.drive;
    if drives.is_empty() {
        return Err(invalid(path, "drive", "no [[drive]] entries"));
    }
    if drives.len() > MAX_JOINTS {
        return Err(invalid(
            path,
            "drive",
            format!("{} drives, at most {MAX_JOINTS}", drives.len()),
        ));
    }
    for (i, d) in drives.iter().enumerate() {
        validate_drive(path, i, d)?;
        if drives[..i].iter().any(|o| o.joint == d.joint) {
            return Err(invalid(
                path,
                format!("drive[{i}].joint"),
                format!("joint {:?} appears twice", d.joint),
            ));
        }
    }
    drives.sort_by_key(|d| d.bus_position);
    for (i, d) in drives.iter().enumerate() {
        if usize::from(d.bus_position) != i {
            return Err(invalid(
                path,
                "drive.bus_position",
                format!(
                    "bus positions must be 0..{} without gaps or duplicates; position {i} is {}",
                    drives.len(),
                    d.bus_position
                ),
            ));
        }
    }
    Ok(drives)
}

fn validate_drive(path: &Path, i: usize, d: &DriveConfig) -> Result<(), ConfigError> {
    let key = |k: &str| format!("drive[{i}].{k}");
    // Also large enough that every count maps to a finite position (a subnormal factor made
    // `i32::MAX / counts_per_unit` infinite).
    if !(d.counts_per_unit.is_finite()
        && d.counts_per_unit > 0.0
        && (f64::from(i32::MAX) / d.counts_per_unit).is_finite())
    {
        return Err(invalid(
            path,
            key("counts_per_unit"),
            format!(
                "must be finite and > 0, large enough that i32::MAX counts are a finite position, is {}",
                d.counts_per_unit
            ),
        ));
    }
    if d.sign != 1 && d.sign != -1 {
        return Err(invalid(
            path,
            key("sign"),
            format!("must be 1 or -1, is {}", d.sign),
        ));
    }
    if !d.offset.is_finite() {
        return Err(invalid(path, key("offset"), "must be finite"));
    }
    // The ESC's SM watchdog time register is 16 bit in units of 100 us (divider 2498).
    if !(d.sm_watchdog_ms.is_finite() && d.sm_watchdog_ms > 0.0 && d.sm_watchdog_ms <= 6553.5) {
        return Err(invalid(
            path,
            key("sm_watchdog_ms"),
            format!("must be in (0, 6553.5] ms, is {}", d.sm_watchdog_ms),
        ));
    }
    if !(0..=3).contains(&d.abort_connection_option) {
        return Err(invalid(
            path,
            key("abort_connection_option"),
            format!(
                "must be 0 (none), 1 (fault), 2 (disable voltage) or 3 (quick stop), is {}",
                d.abort_connection_option
            ),
        ));
    }
    for (side, entries, required) in [
        (
            "outputs",
            &d.pdo.outputs,
            &[objects::CONTROLWORD, objects::MODE][..],
        ),
        (
            "inputs",
            &d.pdo.inputs,
            &[objects::STATUSWORD, objects::POSITION_ACTUAL][..],
        ),
    ] {
        if entries.len() > objects::MAX_PDO_ENTRIES {
            return Err(invalid(
                path,
                key(&format!("pdo.{side}")),
                format!("at most {} entries", objects::MAX_PDO_ENTRIES),
            ));
        }
        for (j, e) in entries.iter().enumerate() {
            if !matches!(e.bits, 8 | 16 | 32) {
                return Err(invalid(
                    path,
                    key(&format!("pdo.{side}[{j}].bits")),
                    format!("must be 8, 16 or 32, is {}", e.bits),
                ));
            }
            if let Some(expected) = objects::known_bits(e.index)
                && e.subindex == 0
                && expected != e.bits
            {
                return Err(invalid(
                    path,
                    key(&format!("pdo.{side}[{j}].bits")),
                    format!(
                        "object {:#06x} has {expected} bits, not {}",
                        e.index, e.bits
                    ),
                ));
            }
        }
        for r in required {
            if !entries.iter().any(|e| e.index == *r) {
                return Err(invalid(
                    path,
                    key(&format!("pdo.{side}")),
                    format!("must map object {r:#06x}"),
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn root() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
    }

    fn drives_text() -> String {
        std::fs::read_to_string(root().join("config/ethercat/drives.toml")).expect("drives")
    }

    fn drive_err(text: &str) -> String {
        parse_drives(Path::new("d.toml"), text)
            .expect_err("must fail")
            .to_string()
    }

    #[test]
    fn drive_table_errors_name_drive_and_key() {
        let e = drive_err(&drives_text().replacen("sign = -1", "sign = 2", 1));
        assert!(e.contains("d.toml") && e.contains("drive[2].sign"), "{e}");
        let e = drive_err(&drives_text().replacen(
            "counts_per_unit = 1000000.0",
            "counts_per_unit = 0.0",
            1,
        ));
        assert!(e.contains("drive[0].counts_per_unit"), "{e}");
        let e = drive_err(&drives_text().replacen("bus_position = 8", "bus_position = 9", 1));
        assert!(e.contains("bus_position"), "{e}");
        let e = drive_err(&drives_text().replacen("joint = \"joint2\"", "joint = \"joint1\"", 1));
        assert!(e.contains("drive[1].joint"), "{e}");
        let e = drive_err(&drives_text().replacen(
            "abort_connection_option = 3",
            "abort_connection_option = 7",
            1,
        ));
        assert!(e.contains("drive[0].abort_connection_option"), "{e}");
    }

    #[test]
    fn pdo_mappings_are_checked() {
        let custom = r#"
[[drive]]
joint = "joint1"
bus_position = 0
counts_per_unit = 1000.0
[drive.pdo]
outputs = [ { index = 0x6040, bits = 16 }, { index = 0x6060, bits = 8 }, { index = 0x60FF, bits = 32 } ]
inputs = [ { index = 0x6041, bits = 16 }, { index = 0x6064, bits = 32 } ]
"#;
        let d = parse_drives(Path::new("d.toml"), custom).expect("custom mapping");
        assert_eq!(d[0].pdo.output_bytes(), 7);
        assert_eq!(d[0].pdo.input_bytes(), 6);
        assert_eq!(d[0].sm_watchdog_ms, 100.0);
        let e = drive_err(&custom.replace("{ index = 0x6060, bits = 8 }, ", ""));
        assert!(
            e.contains("drive[0].pdo.outputs") && e.contains("0x6060"),
            "{e}"
        );
        let e = drive_err(&custom.replace(
            "{ index = 0x6064, bits = 32 }",
            "{ index = 0x6064, bits = 16 }",
        ));
        assert!(e.contains("drive[0].pdo.inputs[1].bits"), "{e}");
    }
}
