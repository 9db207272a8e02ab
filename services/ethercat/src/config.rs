//! The stage's configuration (`config/ethercat/sim.toml`, `target.toml`) and the drive table
//! (`config/ethercat/drives.toml`) it shares with the simulator.
//!
//! Relative paths inside a configuration file (`drives`, `robot.urdf`) resolve against a base
//! directory: [`EthercatConfig::load`] uses the current directory of the process (run the stage
//! from the repository root, as the supervisor does); [`EthercatConfig::load_with_base`] takes
//! it explicitly (tests).
//!
//! Every error names the file, the key and the reason.
//!
//! ```
//! # let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
//! use touchplan_ethercat::config::{EthercatConfig, BackendKind, load_drives};
//! let cfg = EthercatConfig::load_with_base(
//!     std::path::Path::new(root).join("config/ethercat/sim.toml"), root).unwrap();
//! assert_eq!(cfg.backend, BackendKind::Sim);
//! assert_eq!(cfg.drives.len(), 9);
//! // The simulator reads the same drive table:
//! let drives = load_drives(std::path::Path::new(root).join("config/ethercat/drives.toml")).unwrap();
//! assert_eq!(drives, cfg.drives);
//! ```

use serde::Deserialize;
use std::path::{Path, PathBuf};
use touchplan_ipc::MAX_JOINTS;
use touchplan_ipc::rt::RtSettings;

/// Errors of loading the configuration: each names the file, and where it can, the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Read {
        /// The file.
        file: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not valid TOML or does not match the schema (unknown key, wrong type).
    #[error("{file}: {reason}")]
    Parse {
        /// The file.
        file: PathBuf,
        /// toml's message (it names the key and the line).
        reason: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{file}: key `{key}`: {reason}")]
    Invalid {
        /// The file.
        file: PathBuf,
        /// The key (dotted path, `drive[3].sign`).
        key: String,
        /// Why it is refused.
        reason: String,
    },
}

fn invalid(file: &Path, key: impl Into<String>, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        file: file.to_path_buf(),
        key: key.into(),
        reason: reason.into(),
    }
}

/// Which bus the stage drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    /// Process data exchanged with `touchplan-sim` over iceoryx2.
    Sim,
    /// A real EtherCAT MainDevice (ethercrab) on a raw socket.
    Ethercrab,
}

/// The drives' operating mode (CiA 402 object 0x6060).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OperatingMode {
    /// Cyclic synchronous velocity (0x6060 = 9): the stage sends target velocities.
    Csv,
    /// Cyclic synchronous position (0x6060 = 8): the stage sends target positions (integrated
    /// from velocity commands, or the commanded positions).
    Csp,
}

impl OperatingMode {
    /// The 0x6060 code.
    pub fn code(self) -> i8 {
        match self {
            Self::Csv => 9,
            Self::Csp => 8,
        }
    }
}

/// The robot model the joint limits come from.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// URDF file (relative: against the base directory).
    pub urdf: PathBuf,
    /// Base link name.
    #[serde(default = "default_base")]
    pub base_link: String,
    /// Tip link name.
    #[serde(default = "default_tip")]
    pub tip_link: String,
}

fn default_base() -> String {
    "base_link".into()
}
fn default_tip() -> String {
    "tool0".into()
}

/// Settings of the sim backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimBackendConfig {
    /// How long to wait for the simulator's answer after sending the outputs (us).
    #[serde(default = "default_answer_timeout")]
    pub answer_timeout_us: u64,
}

fn default_answer_timeout() -> u64 {
    500
}

impl Default for SimBackendConfig {
    fn default() -> Self {
        Self {
            answer_timeout_us: default_answer_timeout(),
        }
    }
}

/// Settings of the ethercrab backend.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EthercrabConfig {
    /// Network interface of the bus.
    pub interface: String,
    /// Timeout of one PDU round trip (us).
    #[serde(default = "default_pdu_timeout")]
    pub pdu_timeout_us: u64,
    /// Timeout of one mailbox (SDO) transfer (ms).
    #[serde(default = "default_mailbox_timeout")]
    pub mailbox_timeout_ms: u64,
    /// Timeout of one state transition (ms).
    #[serde(default = "default_transition_timeout")]
    pub state_transition_timeout_ms: u64,
}

fn default_pdu_timeout() -> u64 {
    1000
}
fn default_mailbox_timeout() -> u64 {
    100
}
fn default_transition_timeout() -> u64 {
    5000
}

/// One object in a PDO mapping.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdoEntry {
    /// Object index (e.g. 0x6040).
    pub index: u16,
    /// Sub-index.
    #[serde(default)]
    pub subindex: u8,
    /// Size in bits (8, 16 or 32).
    pub bits: u8,
}

impl PdoEntry {
    /// An entry.
    pub const fn new(index: u16, subindex: u8, bits: u8) -> Self {
        Self {
            index,
            subindex,
            bits,
        }
    }

    /// The 32-bit mapping value written to 0x1600/0x1A00: index << 16 | subindex << 8 | bits.
    pub fn mapping_value(&self) -> u32 {
        (u32::from(self.index) << 16) | (u32::from(self.subindex) << 8) | u32::from(self.bits)
    }
}

/// CiA 402 object indices the stage knows.
pub mod objects {
    /// Controlword (u16, output).
    pub const CONTROLWORD: u16 = 0x6040;
    /// Statusword (u16, input).
    pub const STATUSWORD: u16 = 0x6041;
    /// Modes of operation (i8, output).
    pub const MODE: u16 = 0x6060;
    /// Modes of operation display (i8, input).
    pub const MODE_DISPLAY: u16 = 0x6061;
    /// Position actual value (i32, input).
    pub const POSITION_ACTUAL: u16 = 0x6064;
    /// Velocity actual value (i32, input).
    pub const VELOCITY_ACTUAL: u16 = 0x606C;
    /// Target position (i32, output).
    pub const TARGET_POSITION: u16 = 0x607A;
    /// Target velocity (i32, output).
    pub const TARGET_VELOCITY: u16 = 0x60FF;
    /// Error code (u16, input).
    pub const ERROR_CODE: u16 = 0x603F;
    /// Abort connection option code (i16, written in PRE-OP).
    pub const ABORT_CONNECTION_OPTION: u16 = 0x6007;
}

/// The PDO mapping of one drive: the objects of its RxPDO (outputs, 0x1600) and TxPDO
/// (inputs, 0x1A00), in image order.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdoMapping {
    /// RxPDO (main device -> drive) entries.
    #[serde(default = "PdoMapping::default_outputs")]
    pub outputs: Vec<PdoEntry>,
    /// TxPDO (drive -> main device) entries.
    #[serde(default = "PdoMapping::default_inputs")]
    pub inputs: Vec<PdoEntry>,
}

impl PdoMapping {
    /// 0x6040 controlword u16, 0x60FF target velocity i32, 0x607A target position i32, 0x6060 mode i8.
    pub fn default_outputs() -> Vec<PdoEntry> {
        use objects::*;
        vec![
            PdoEntry::new(CONTROLWORD, 0, 16),
            PdoEntry::new(TARGET_VELOCITY, 0, 32),
            PdoEntry::new(TARGET_POSITION, 0, 32),
            PdoEntry::new(MODE, 0, 8),
        ]
    }

    /// 0x6041 statusword u16, 0x6064 position actual i32, 0x606C velocity actual i32,
    /// 0x6061 mode display i8.
    pub fn default_inputs() -> Vec<PdoEntry> {
        use objects::*;
        vec![
            PdoEntry::new(STATUSWORD, 0, 16),
            PdoEntry::new(POSITION_ACTUAL, 0, 32),
            PdoEntry::new(VELOCITY_ACTUAL, 0, 32),
            PdoEntry::new(MODE_DISPLAY, 0, 8),
        ]
    }

    /// Bytes of the output image of this drive.
    pub fn output_bytes(&self) -> usize {
        self.outputs.iter().map(|e| usize::from(e.bits) / 8).sum()
    }

    /// Bytes of the input image of this drive.
    pub fn input_bytes(&self) -> usize {
        self.inputs.iter().map(|e| usize::from(e.bits) / 8).sum()
    }
}

impl Default for PdoMapping {
    fn default() -> Self {
        Self {
            outputs: Self::default_outputs(),
            inputs: Self::default_inputs(),
        }
    }
}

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

fn read(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        file: path.to_path_buf(),
        source,
    })
}

fn parse<T: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        file: path.to_path_buf(),
        reason: e.to_string().trim_end().to_string(),
    })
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
        if entries.len() > crate::pdo::MAX_PDO_ENTRIES {
            return Err(invalid(
                path,
                key(&format!("pdo.{side}")),
                format!("at most {} entries", crate::pdo::MAX_PDO_ENTRIES),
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
            if let Some(expected) = crate::pdo::known_bits(e.index)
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

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    backend: BackendKind,
    #[serde(default = "default_period")]
    cycle_period_us: u64,
    #[serde(default = "default_mode")]
    mode: OperatingMode,
    #[serde(default = "default_miss_limit")]
    miss_limit: u32,
    #[serde(default = "default_hold_ramp")]
    hold_ramp_s: f64,
    #[serde(default = "default_retries")]
    fault_reset_retries: u32,
    drives: PathBuf,
    robot: RobotConfig,
    #[serde(default)]
    rt: RtSettings,
    #[serde(default)]
    sim: SimBackendConfig,
    #[serde(default)]
    ethercrab: Option<EthercrabConfig>,
}

fn default_period() -> u64 {
    1000
}
fn default_mode() -> OperatingMode {
    OperatingMode::Csv
}
fn default_miss_limit() -> u32 {
    3
}
fn default_hold_ramp() -> f64 {
    0.1
}
fn default_retries() -> u32 {
    3
}

/// The stage's configuration, validated, with paths resolved and the drive table loaded.
#[derive(Debug, Clone, PartialEq)]
pub struct EthercatConfig {
    /// The file it came from.
    pub file: PathBuf,
    /// Which bus.
    pub backend: BackendKind,
    /// The cycle period (us).
    pub cycle_period_us: u64,
    /// The drives' operating mode.
    pub mode: OperatingMode,
    /// Commands missing in a row before the hold.
    pub miss_limit: u32,
    /// Ramp to zero velocity within this time (s).
    pub hold_ramp_s: f64,
    /// Fault-reset attempts per drive before giving up.
    pub fault_reset_retries: u32,
    /// The drive table's file (resolved).
    pub drives_file: PathBuf,
    /// The drive table, in bus order.
    pub drives: Vec<DriveConfig>,
    /// The robot model (urdf resolved).
    pub robot: RobotConfig,
    /// Real-time settings of the stage's process.
    pub rt: RtSettings,
    /// Sim backend settings.
    pub sim: SimBackendConfig,
    /// Ethercrab backend settings (required when `backend = "ethercrab"`).
    pub ethercrab: Option<EthercrabConfig>,
}

impl EthercatConfig {
    /// Bad exchanges in a row after which the bus counts as lost (a Fault): the smallest
    /// process-data watchdog of the drive table (`sm_watchdog_ms`), in cycles, at least 1.
    pub fn bus_fault_limit(&self) -> u32 {
        let ms = self
            .drives
            .iter()
            .map(|d| d.sm_watchdog_ms)
            .fold(f64::INFINITY, f64::min);
        if !ms.is_finite() {
            return 0;
        }
        let cycles = (ms * 1000.0 / self.cycle_period_us.max(1) as f64).ceil();
        cycles.clamp(1.0, f64::from(u32::MAX)) as u32
    }

    /// Loads `path`; relative paths inside resolve against the current directory.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        Self::load_with_base(path, ".")
    }

    /// Loads `path`; relative paths inside resolve against `base`.
    pub fn load_with_base(
        path: impl AsRef<Path>,
        base: impl AsRef<Path>,
    ) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        Self::parse(path, &read(path)?, base.as_ref())
    }

    /// Parses a configuration text (`path` names it in errors); relative paths against `base`.
    pub fn parse(path: &Path, text: &str, base: &Path) -> Result<Self, ConfigError> {
        let raw: RawConfig = parse(path, text)?;
        if !(100..=100_000).contains(&raw.cycle_period_us) {
            return Err(invalid(
                path,
                "cycle_period_us",
                format!("must be in 100..=100000, is {}", raw.cycle_period_us),
            ));
        }
        if raw.miss_limit == 0 {
            return Err(invalid(path, "miss_limit", "must be at least 1"));
        }
        let period_s = raw.cycle_period_us as f64 * 1e-6;
        if !(raw.hold_ramp_s.is_finite() && raw.hold_ramp_s >= period_s && raw.hold_ramp_s <= 10.0)
        {
            return Err(invalid(
                path,
                "hold_ramp_s",
                format!(
                    "must be between one cycle ({period_s} s) and 10 s, is {}",
                    raw.hold_ramp_s
                ),
            ));
        }
        if raw.sim.answer_timeout_us == 0 || raw.sim.answer_timeout_us >= raw.cycle_period_us {
            return Err(invalid(
                path,
                "sim.answer_timeout_us",
                format!(
                    "must be in 1..{} (less than the cycle), is {}",
                    raw.cycle_period_us, raw.sim.answer_timeout_us
                ),
            ));
        }
        if raw.backend == BackendKind::Ethercrab {
            match &raw.ethercrab {
                None => {
                    return Err(invalid(
                        path,
                        "ethercrab",
                        "backend = \"ethercrab\" needs an [ethercrab] table with `interface`",
                    ));
                }
                Some(e) if e.interface.is_empty() => {
                    return Err(invalid(path, "ethercrab.interface", "must not be empty"));
                }
                _ => {}
            }
        }
        let drives_file = base.join(&raw.drives);
        let drives = load_drives(&drives_file).map_err(|e| match e {
            ConfigError::Read { file, source } => invalid(
                path,
                "drives",
                format!("cannot read {}: {source}", file.display()),
            ),
            other => other,
        })?;
        let mut robot = raw.robot;
        robot.urdf = base.join(&robot.urdf);
        Ok(Self {
            file: path.to_path_buf(),
            backend: raw.backend,
            cycle_period_us: raw.cycle_period_us,
            mode: raw.mode,
            miss_limit: raw.miss_limit,
            hold_ramp_s: raw.hold_ramp_s,
            fault_reset_retries: raw.fault_reset_retries,
            drives_file,
            drives,
            robot,
            rt: raw.rt,
            sim: raw.sim,
            ethercrab: raw.ethercrab,
        })
    }

    /// The cycle period in seconds.
    pub fn period_s(&self) -> f64 {
        self.cycle_period_us as f64 * 1e-6
    }

    /// Loads the robot model and matches every drive to a joint of the chain: the joint
    /// limits of each drive, in bus order. Every chain joint must have exactly one drive.
    pub fn joint_limits(&self) -> Result<Vec<JointLimits>, ConfigError> {
        let chain = touchplan_kinematics::Chain::from_urdf_file(
            &self.robot.urdf,
            &self.robot.base_link,
            &self.robot.tip_link,
        )
        .map_err(|e| invalid(&self.file, "robot.urdf", e.to_string()))?;
        limits_for(&self.drives_file, &self.drives, &chain)
    }
}

/// The limits of one joint, from the robot model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower position limit (m or rad).
    pub lower: f64,
    /// Upper position limit (m or rad).
    pub upper: f64,
    /// Velocity limit (m/s or rad/s), > 0.
    pub max_velocity: f64,
}

/// Matches drives to the chain's joints; the limits in drive (bus) order.
pub fn limits_for(
    drives_file: &Path,
    drives: &[DriveConfig],
    chain: &touchplan_kinematics::Chain,
) -> Result<Vec<JointLimits>, ConfigError> {
    if drives.len() != chain.dof() {
        return Err(invalid(
            drives_file,
            "drive",
            format!(
                "{} drives for a chain of {} joints: every joint needs exactly one drive",
                drives.len(),
                chain.dof()
            ),
        ));
    }
    let mut out = Vec::with_capacity(drives.len());
    for (i, d) in drives.iter().enumerate() {
        let Some(j) = chain.joint_index(&d.joint) else {
            return Err(invalid(
                drives_file,
                format!("drive[{i}].joint"),
                format!("{:?} is not an actuated joint of the robot model", d.joint),
            ));
        };
        let joint = &chain.joints()[j];
        let (lower, upper) = if joint.lower.is_finite() && joint.upper.is_finite() {
            (joint.lower, joint.upper)
        } else {
            (f64::NEG_INFINITY, f64::INFINITY)
        };
        if !(joint.max_velocity.is_finite() && joint.max_velocity > 0.0) {
            return Err(invalid(
                drives_file,
                format!("drive[{i}].joint"),
                format!(
                    "joint {:?} has no positive velocity limit in the robot model",
                    d.joint
                ),
            ));
        }
        out.push(JointLimits {
            lower,
            upper,
            max_velocity: joint.max_velocity,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn root() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
    }

    #[test]
    fn the_shipped_configs_load() {
        for f in ["sim.toml", "target.toml"] {
            let cfg =
                EthercatConfig::load_with_base(root().join("config/ethercat").join(f), root())
                    .expect(f);
            assert_eq!(cfg.drives.len(), 9);
            let limits = cfg.joint_limits().expect("limits");
            assert_eq!(limits.len(), 9);
            assert_eq!(limits[0].max_velocity, 0.5);
            assert_eq!(cfg.drives[2].sign, -1);
            assert_eq!(cfg.drives[0].pdo, PdoMapping::default());
        }
    }

    fn sim_text() -> String {
        std::fs::read_to_string(root().join("config/ethercat/sim.toml")).expect("sim.toml")
    }

    fn err_of(text: &str) -> String {
        EthercatConfig::parse(Path::new("x.toml"), text, &root())
            .expect_err("must fail")
            .to_string()
    }

    #[test]
    fn unknown_keys_are_refused_with_file_and_key() {
        let e = err_of(&format!("{}\nbogus = 1\n", sim_text()));
        assert!(e.contains("x.toml") && e.contains("bogus"), "{e}");
    }

    #[test]
    fn bad_values_name_their_key() {
        let e = err_of(&sim_text().replace("miss_limit = 3", "miss_limit = 0"));
        assert!(e.contains("`miss_limit`"), "{e}");
        let e = err_of(&sim_text().replace("hold_ramp_s = 0.1", "hold_ramp_s = -1.0"));
        assert!(e.contains("`hold_ramp_s`"), "{e}");
        let e = err_of(&sim_text().replace("backend = \"sim\"", "backend = \"ethercrab\""));
        assert!(e.contains("`ethercrab`"), "{e}");
        let e = err_of(&sim_text().replace("mode = \"csv\"", "mode = \"torque\""));
        assert!(e.contains("mode") || e.contains("torque"), "{e}");
        let e = err_of(&sim_text().replace("drives.toml", "nothere.toml"));
        assert!(e.contains("`drives`") && e.contains("nothere"), "{e}");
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

    #[test]
    fn drives_must_match_the_chain() {
        let cfg = EthercatConfig::load_with_base(root().join("config/ethercat/sim.toml"), root())
            .expect("cfg");
        let chain =
            touchplan_kinematics::Chain::from_urdf_file(&cfg.robot.urdf, "base_link", "tool0")
                .expect("chain");
        let mut drives = cfg.drives.clone();
        drives[4].joint = "tactile_joint4".into();
        let e = limits_for(Path::new("d.toml"), &drives, &chain)
            .expect_err("fixed joint")
            .to_string();
        assert!(e.contains("drive[4].joint"), "{e}");
        let e = limits_for(Path::new("d.toml"), &drives[..8], &chain)
            .expect_err("too few")
            .to_string();
        assert!(e.contains("8 drives"), "{e}");
    }
}
