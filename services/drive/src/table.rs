//! The drive table (`config/ethercat/drives.toml`): one `[[drive]]` per drive axis, and the
//! other SubDevices of the bus as `[[subdevice]]`; read by the ethercat stage and by the
//! simulator through [`load_drives`] / [`load_bus`], so both sides agree.
//!
//! ```
//! let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
//! let drives = touchplan_drive::load_drives(
//!     std::path::Path::new(root).join("config/ethercat/drives.toml")).unwrap();
//! assert_eq!(drives.len(), 9);
//! assert_eq!(drives[2].sign, -1);
//! ```
//!
//! The keys are documented in `config/ethercat/drives.toml` and `docs/drives.md`.

use crate::error::{ConfigError, invalid, parse, read};
use crate::pdo::{PdoMapping, RawPdo};
use crate::subdevice::{RawSelector, Selector, SubDeviceConfig};
use serde::Deserialize;
use std::path::Path;

/// An SDO download of a drive's PRE-OP configuration beyond the PDOs and the mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartupSdo {
    /// Object index (absolute: axis offsets are not added).
    pub index: u16,
    /// Sub-index.
    #[serde(default)]
    pub subindex: u8,
    /// Size: 8, 16 or 32 bits.
    pub bits: u8,
    /// The value (two's complement for negative values).
    pub value: i64,
}

/// Distributed-clock synchronisation of a drive (`[drive.dc]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveDc {
    /// Activate SYNC0 (0x0981) with the cycle period as its cycle time (0x09A0).
    #[serde(default = "yes")]
    pub sync0: bool,
    /// SYNC0 shift against the stage's cycle (ns): when the drive samples and applies its
    /// process data, after the cycle frame passed the reference clock.
    #[serde(default)]
    pub shift_ns: i64,
    /// Write the sync mode (2 = DC SYNC0) and cycle time to 0x1C32/0x1C33 (most drives need
    /// it; some take the mode from 0x0981 alone).
    #[serde(default = "yes")]
    pub sync_objects: bool,
}

fn yes() -> bool {
    true
}

/// The stage's velocity loop of a drive in cyclic synchronous torque (`[drive.torque]`):
/// `torque = clamp(gain * (v_cmd - v_actual), -max, max)` in 0.1 % of the rated torque.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TorqueLoop {
    /// 0.1 % of rated torque per (m/s or rad/s) of velocity error.
    pub gain: f64,
    /// Largest torque sent (0.1 % of rated torque).
    pub max_permille: u16,
}

/// One drive axis of the drive table (`[[drive]]` in `drives.toml`), validated.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveConfig {
    /// URDF joint name.
    pub joint: String,
    /// This drive's index in the process data arrays (0..n, the order of the joints' drives).
    /// Without `subdevice`, also its SubDevice's position on the bus.
    pub bus_position: u16,
    /// Encoder counts per m or rad; velocities are in counts/s with the same factor.
    pub counts_per_unit: f64,
    /// +1 or -1.
    pub sign: i8,
    /// Joint position at zero counts (m or rad).
    pub offset: f64,
    /// SyncManager watchdog time (ms), written in PRE-OP.
    pub sm_watchdog_ms: f64,
    /// 0x6007 abort connection option code (0 none, 1 fault, 2 disable voltage, 3 quick
    /// stop), written in PRE-OP only when given (the object is optional in CiA 402).
    pub abort_connection_option: Option<i16>,
    /// PDO mapping and assignment.
    pub pdo: PdoMapping,
    /// Its SubDevice on the bus.
    pub subdevice: Selector,
    /// Axis of a multi-axis drive (its objects at 0x6000 + 0x800 * axis).
    pub axis: u8,
    /// Further SDO downloads in PRE-OP, in order.
    pub sdo: Vec<StartupSdo>,
    /// Distributed-clock synchronisation (absent: free run / SM-synchronous).
    pub dc: Option<DriveDc>,
    /// The velocity loop in cyclic synchronous torque.
    pub torque: Option<TorqueLoop>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDrive {
    joint: String,
    bus_position: u16,
    counts_per_unit: f64,
    #[serde(default = "default_sign")]
    sign: i8,
    #[serde(default)]
    offset: f64,
    #[serde(default = "default_watchdog")]
    sm_watchdog_ms: f64,
    abort_connection_option: Option<i16>,
    #[serde(default)]
    pdo: RawPdo,
    subdevice: Option<RawSelector>,
    #[serde(default)]
    axis: u8,
    #[serde(default)]
    sdo: Vec<StartupSdo>,
    dc: Option<DriveDc>,
    torque: Option<TorqueLoop>,
}

fn default_sign() -> i8 {
    1
}
fn default_watchdog() -> f64 {
    100.0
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
    drive: Vec<RawDrive>,
    #[serde(default)]
    subdevice: Vec<SubDeviceConfig>,
}

/// The whole table: the drives (in drive order) and the other SubDevices.
#[derive(Debug, Clone, PartialEq)]
pub struct BusTable {
    /// Drive axes, sorted by `bus_position` (0..n).
    pub drives: Vec<DriveConfig>,
    /// Couplers and I/O terminals.
    pub subdevices: Vec<SubDeviceConfig>,
}

/// Loads and validates a drive table (`drives.toml`): the drives, the function the simulator
/// uses. The drives are returned sorted by `bus_position`, which must be 0..n without gaps.
pub fn load_drives(path: impl AsRef<Path>) -> Result<Vec<DriveConfig>, ConfigError> {
    Ok(load_bus(path)?.drives)
}

/// [`load_drives`] from a string (`path` is only used in errors).
pub fn parse_drives(path: &Path, text: &str) -> Result<Vec<DriveConfig>, ConfigError> {
    Ok(parse_bus(path, text)?.drives)
}

/// Loads and validates the whole table (drives and other SubDevices).
pub fn load_bus(path: impl AsRef<Path>) -> Result<BusTable, ConfigError> {
    let path = path.as_ref();
    parse_bus(path, &read(path)?)
}

/// [`load_bus`] from a string.
pub fn parse_bus(path: &Path, text: &str) -> Result<BusTable, ConfigError> {
    let file: DriveFile = parse(path, text)?;
    if file.drive.is_empty() {
        return Err(invalid(path, "drive", "no [[drive]] entries"));
    }
    // Explicit selectors are needed as soon as drive index and bus position can differ.
    let explicit = !file.subdevice.is_empty()
        || file
            .drive
            .iter()
            .any(|d| d.subdevice.is_some() || d.axis > 0);
    let mut drives = Vec::with_capacity(file.drive.len());
    for (i, d) in file.drive.into_iter().enumerate() {
        let subdevice = match &d.subdevice {
            Some(s) => s
                .resolve()
                .map_err(|r| invalid(path, format!("drive[{i}].subdevice"), r))?,
            None if explicit => {
                return Err(invalid(
                    path,
                    format!("drive[{i}].subdevice"),
                    "needed when the table has [[subdevice]] entries, multi-axis drives or other \
                     selectors (a drive's index and its bus position then differ)",
                ));
            }
            None => Selector::Position(d.bus_position),
        };
        drives.push(DriveConfig {
            pdo: d.pdo.resolve(d.axis),
            joint: d.joint,
            bus_position: d.bus_position,
            counts_per_unit: d.counts_per_unit,
            sign: d.sign,
            offset: d.offset,
            sm_watchdog_ms: d.sm_watchdog_ms,
            abort_connection_option: d.abort_connection_option,
            subdevice,
            axis: d.axis,
            sdo: d.sdo,
            dc: d.dc,
            torque: d.torque,
        });
    }
    crate::validate::drives(path, &mut drives)?;
    crate::validate::topology(path, &drives, &file.subdevice)?;
    Ok(BusTable {
        drives,
        subdevices: file.subdevice,
    })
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
        // absent: not written (the object is optional in CiA 402)
        let d = parse_drives(
            Path::new("d.toml"),
            &drives_text().replace("abort_connection_option = 3\n", ""),
        )
        .expect("without 0x6007");
        assert!(d.iter().all(|d| d.abort_connection_option.is_none()));
    }

    const TOPOLOGY: &str = r#"
[[subdevice]]
name = "coupler"
kind = "coupler"
position = 0
[[subdevice]]
name = "digital io"
kind = "io"
vendor_id = 2
product_code = 0x07D83052
input_bytes = 2
io = [ { name = "estop_ok", direction = "input", byte = 0, bit = 0 } ]
[[drive]]
joint = "j1"
bus_position = 0
counts_per_unit = 1000.0
subdevice = { position = 1 }
[[drive]]
joint = "j2"
bus_position = 1
counts_per_unit = 1000.0
subdevice = { vendor_id = 0xE0C0DE, product_code = 0x10402 }
[drive.dc]
shift_ns = 250000
[[drive]]
joint = "j3"
bus_position = 2
axis = 1
counts_per_unit = 1000.0
subdevice = { vendor_id = 0xE0C0DE, product_code = 0x10402 }
[drive.dc]
shift_ns = 250000
[[drive]]
joint = "j4"
bus_position = 3
counts_per_unit = 1000.0
subdevice = { position = 4 }
[drive.pdo]
assignment = "fixed"
"#;

    #[test]
    fn a_topology_with_couplers_io_and_a_two_axis_drive() {
        let t = parse_bus(Path::new("t.toml"), TOPOLOGY).expect("topology");
        assert_eq!(t.drives.len(), 4);
        assert_eq!(t.subdevices.len(), 2);
        assert_eq!(t.drives[2].axis, 1);
        assert_eq!(t.drives[2].pdo.rx_pdo, 0x1610);
        assert_eq!(t.drives[2].pdo.outputs[0].index, 0x6840);
        assert_eq!(t.drives[3].pdo.assignment, crate::pdo::Assignment::Fixed);
        assert_eq!(t.drives[1].dc.map(|d| d.shift_ns), Some(250_000));
        assert_eq!(t.drives[0].subdevice, Selector::Position(1));
        let err = |text: String| {
            parse_bus(Path::new("t.toml"), &text)
                .expect_err("must fail")
                .to_string()
        };
        // a drive without a selector where positions and indices differ
        let e = err(TOPOLOGY.replacen("subdevice = { position = 1 }\n", "", 1));
        assert!(e.contains("drive[0].subdevice"), "{e}");
        // the same axis twice on one SubDevice
        let e = err(TOPOLOGY.replacen("axis = 1\n", "", 1));
        assert!(e.contains("drive[2].axis"), "{e}");
        // axes of one SubDevice with different DC
        let e = err(TOPOLOGY.replacen("shift_ns = 250000", "shift_ns = 1", 1));
        assert!(e.contains(".dc"), "{e}");
        // one position twice
        let e = err(TOPOLOGY.replace(
            "subdevice = { position = 4 }",
            "subdevice = { position = 0 }",
        ));
        assert!(
            e.contains("already subdevice") || e.contains("already"),
            "{e}"
        );
        // axis 0's object on axis 1
        let e = err(TOPOLOGY.replace(
            "axis = 1\ncounts_per_unit = 1000.0\nsubdevice = { vendor_id = 0xE0C0DE, product_code = 0x10402 }\n",
            "axis = 1\ncounts_per_unit = 1000.0\nsubdevice = { vendor_id = 0xE0C0DE, product_code = 0x10402 }\n[drive.pdo]\noutputs = [ { index = 0x6040, bits = 16 } ]\n",
        ));
        assert!(
            e.contains("drive[2].pdo.outputs[0].index") && e.contains("another axis"),
            "{e}"
        );
        // a coupler with process data; an I/O point past the image
        let e = err(TOPOLOGY.replacen(
            "kind = \"coupler\"\n",
            "kind = \"coupler\"\ninput_bytes = 1\n",
            1,
        ));
        assert!(e.contains("subdevice[0].kind"), "{e}");
        let e = err(TOPOLOGY.replace("byte = 0, bit = 0", "byte = 2, bit = 0"));
        assert!(e.contains("subdevice[1].io[0].byte"), "{e}");
        let e = err(TOPOLOGY.replace(
            "position = 0\n[[subdevice]]",
            "position = 0\nvendor_id = 1\n[[subdevice]]",
        ));
        assert!(e.contains("subdevice[0]"), "{e}");
        // startup SDOs are range checked
        let e = err(format!(
            "{TOPOLOGY}[[drive.sdo]]\nindex = 0x2000\nbits = 8\nvalue = 300\n"
        ));
        assert!(e.contains("drive[3].sdo[0].value"), "{e}");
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
