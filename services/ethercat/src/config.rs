//! The stage's configuration (`config/ethercat/sim.toml`, `target.toml`): the cycle, the
//! backend, the robot model and the drive table it names (loaded with the drive contract's
//! [`touchplan_drive::load_drives`], as the simulator loads it).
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
//! use touchplan_ethercat::config::{EthercatConfig, BackendKind};
//! let cfg = EthercatConfig::load_with_base(
//!     std::path::Path::new(root).join("config/ethercat/sim.toml"), root).unwrap();
//! assert_eq!(cfg.backend, BackendKind::Sim);
//! assert_eq!(cfg.drives.len(), 9);
//! // The simulator reads the same drive table:
//! let drives = touchplan_drive::load_drives(
//!     std::path::Path::new(root).join("config/ethercat/drives.toml")).unwrap();
//! assert_eq!(drives, cfg.drives);
//! ```

use crate::limits::{JointLimits, limits_for};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use touchplan_drive::error::{invalid, parse, read};
use touchplan_drive::load_bus;
pub use touchplan_drive::{ConfigError, DriveConfig, OperatingMode, SubDeviceConfig};
use touchplan_runtime::rt::RtSettings;

/// Which bus the stage drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    /// Process data exchanged with `touchplan-sim` over iceoryx2.
    Sim,
    /// A real EtherCAT MainDevice (ethercrab) on a raw socket.
    Ethercrab,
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
///
/// Two kinds of timeout: start-up ones (bring-up and re-initialisation: discovery, SII, SDO,
/// state transitions), generous because a late answer there fails the whole start-up, and the
/// cycle's one, short because an exchange must end within its cycle (a late answer is a missed
/// cycle, dropped and counted, never an error).
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EthercrabConfig {
    /// Network interface of the bus.
    pub interface: String,
    /// Start-up: timeout of one PDU round trip (ms). A busy desk reads replies ~3 ms late.
    #[serde(default = "default_startup_pdu_timeout")]
    pub startup_pdu_timeout_ms: u64,
    /// Start-up: timeout of one mailbox (SDO) transfer (ms).
    #[serde(default = "default_mailbox_timeout")]
    pub mailbox_timeout_ms: u64,
    /// Start-up: timeout of one state transition (ms).
    #[serde(default = "default_transition_timeout")]
    pub state_transition_timeout_ms: u64,
    /// Cycle: how long one exchange waits for its reply (us; default 90 % of the cycle).
    pub cycle_timeout_us: Option<u64>,
    /// Between two attempts to re-initialise a lost bus (ms).
    #[serde(default = "default_reinit_interval")]
    pub reinit_interval_ms: u64,
    /// Distributed clocks: frames of the static drift compensation at start-up.
    #[serde(default = "default_static_sync")]
    pub dc_static_sync_iterations: u32,
    /// Distributed clocks: the first SYNC0 pulse this long after the configuration (ms).
    #[serde(default = "default_sync_start")]
    pub dc_start_delay_ms: u64,
    /// Distributed clocks: where in the SYNC0 cycle the cycle frame should pass the reference
    /// clock (us after a SYNC0 pulse); the drives' `shift_ns` are relative to it.
    #[serde(default)]
    pub dc_frame_phase_us: u64,
}

fn default_startup_pdu_timeout() -> u64 {
    100
}
fn default_mailbox_timeout() -> u64 {
    500
}
fn default_transition_timeout() -> u64 {
    5000
}
fn default_reinit_interval() -> u64 {
    1000
}
fn default_static_sync() -> u32 {
    1000
}
fn default_sync_start() -> u64 {
    100
}

impl EthercrabConfig {
    /// The cycle timeout (ns) for a cycle of `period_us`.
    pub fn cycle_timeout_ns(&self, period_us: u64) -> u64 {
        self.cycle_timeout_us.unwrap_or(period_us * 9 / 10) * 1000
    }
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
    bus_lost_ms: Option<f64>,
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
    /// The other SubDevices of the bus (couplers, I/O terminals).
    pub subdevices: Vec<SubDeviceConfig>,
    /// No good exchange for this long is the bus lost (ms).
    pub bus_lost_ms: f64,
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
    /// The time without a good exchange after which the bus counts as lost (a Fault), ns:
    /// `bus_lost_ms`, by default the smallest process-data watchdog of the drive table
    /// (`sm_watchdog_ms`: the drives have stopped on their own by then).
    pub fn bus_lost_ns(&self) -> u64 {
        (self.bus_lost_ms * 1e6).round() as u64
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
        let table = load_bus(&drives_file).map_err(|e| match e {
            ConfigError::Read { file, source } => invalid(
                path,
                "drives",
                format!("cannot read {}: {source}", file.display()),
            ),
            other => other,
        })?;
        let drives = table.drives;
        let watchdog = drives
            .iter()
            .map(|d| d.sm_watchdog_ms)
            .fold(f64::INFINITY, f64::min);
        let bus_lost_ms = raw.bus_lost_ms.unwrap_or(watchdog);
        if !(bus_lost_ms.is_finite() && bus_lost_ms >= period_s * 1e3 && bus_lost_ms <= 60_000.0) {
            return Err(invalid(
                path,
                "bus_lost_ms",
                format!("must be between one cycle and 60000 ms, is {bus_lost_ms}"),
            ));
        }
        if raw.mode == OperatingMode::Cst {
            if raw.backend == BackendKind::Sim {
                return Err(invalid(
                    path,
                    "mode",
                    "\"cst\" needs the ethercrab backend (the simulator's drives have no torque)",
                ));
            }
            if let Some(d) = drives.iter().find(|d| d.torque.is_none()) {
                return Err(invalid(
                    &drives_file,
                    format!("drive[{}].torque", d.bus_position),
                    "mode \"cst\" needs a [drive.torque] velocity loop for every drive",
                ));
            }
            let torque = |d: &DriveConfig| {
                let t = touchplan_drive::objects::of_axis(
                    touchplan_drive::objects::TARGET_TORQUE,
                    d.axis,
                );
                d.pdo.outputs.iter().any(|e| e.index == t)
            };
            if let Some(d) = drives.iter().find(|d| !torque(d)) {
                return Err(invalid(
                    &drives_file,
                    format!("drive[{}].pdo.outputs", d.bus_position),
                    "mode \"cst\" needs the target torque (0x6071) mapped",
                ));
            }
        }
        if let Some(e) = &raw.ethercrab {
            let t = e.cycle_timeout_ns(raw.cycle_period_us);
            if t == 0 || t > raw.cycle_period_us * 1000 {
                return Err(invalid(
                    path,
                    "ethercrab.cycle_timeout_us",
                    format!("must be in 1..={} (at most one cycle)", raw.cycle_period_us),
                ));
            }
            if e.startup_pdu_timeout_ms == 0 || e.mailbox_timeout_ms == 0 {
                return Err(invalid(path, "ethercrab", "start-up timeouts must be > 0"));
            }
            if e.dc_frame_phase_us >= raw.cycle_period_us {
                return Err(invalid(
                    path,
                    "ethercrab.dc_frame_phase_us",
                    "must be less than one cycle",
                ));
            }
        }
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
            subdevices: table.subdevices,
            bus_lost_ms,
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
            assert_eq!(cfg.drives[0].pdo, touchplan_drive::PdoMapping::default());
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
}
