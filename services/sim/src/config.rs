//! The simulator's configuration: `config/sim/default.toml` (this crate's file), the scene
//! (`config/scenes/elastic_band.toml`), and the files it shares with the other stages: the
//! drive table `config/ethercat/drives.toml`, the robot `config/robot/crops9.urdf` and the
//! tactile module `config/tactile/link4.toml`.
//!
//! Relative paths inside a file resolve against a base directory: [`SimConfig::load`] uses the
//! current directory (run from the repository root, as the supervisor does, and as the ethercat
//! stage does); [`SimConfig::load_with_base`] takes it explicitly (tests).
//!
//! Every error names the file, the key and the reason.
//!
//! ```
//! let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
//! let cfg = touchplan_sim::SimConfig::load_with_base(
//!     std::path::Path::new(root).join("config/sim/default.toml"), root).unwrap();
//! assert_eq!(cfg.drives.len(), 9);
//! assert_eq!(cfg.scene.band.stiffness_n_per_m, 60.0);
//! ```

use serde::Deserialize;
use std::path::{Path, PathBuf};
use touchplan_drive::DriveConfig;

/// Errors of loading the configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// A file could not be read.
    #[error("{file}: cannot read: {source}")]
    Read {
        /// The file.
        file: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Not valid TOML or not the schema (unknown key, wrong type).
    #[error("{file}: {reason}")]
    Parse {
        /// The file.
        file: PathBuf,
        /// toml's message (names the key and line).
        reason: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{file}: key `{key}`: {reason}")]
    Invalid {
        /// The file.
        file: PathBuf,
        /// The key.
        key: String,
        /// Why.
        reason: String,
    },
    /// The robot model did not load.
    #[error("{file}: robot model: {source}")]
    Robot {
        /// The URDF file.
        file: PathBuf,
        /// The loader's error.
        source: Box<touchplan_kinematics::ModelError>,
    },
    /// The drive table did not load.
    #[error("drive table: {0}")]
    Drives(Box<touchplan_drive::ConfigError>),
    /// The tactile module did not load.
    #[error("tactile module: {0}")]
    Tactile(Box<touchplan_tactile::ConfigError>),
}

fn invalid(file: &Path, key: impl Into<String>, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        file: file.to_path_buf(),
        key: key.into(),
        reason: reason.into(),
    }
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

/// How the power relay behaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
#[value(rename_all = "kebab-case")]
pub enum PowerMode {
    /// The relay obeys `power/command` (the supervisor's dead-man refresh).
    #[default]
    Relay,
    /// Energized from the start, permanently: for running the sim and the ethercat stage
    /// without a supervisor (tests of the earlier stages).
    AlwaysOn,
}

/// `[power]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PowerConfig {
    /// `relay` (default) or `always-on`.
    #[serde(default)]
    pub mode: PowerMode,
    /// The relay drops when no `energize = 1` refresh arrives within the command's
    /// `timeout_ns` (dead-man). `false`: one `energize = 1` latches it until `energize = 0`.
    #[serde(default = "yes")]
    pub require_refresh: bool,
    /// Timeout used when a command carries `timeout_ns = 0` (ms).
    #[serde(default = "default_power_timeout")]
    pub default_timeout_ms: f64,
    /// Period of the relay state publication besides every change (ms).
    #[serde(default = "default_publish")]
    pub publish_period_ms: f64,
}

fn yes() -> bool {
    true
}
fn default_power_timeout() -> f64 {
    50.0
}
fn default_publish() -> f64 {
    10.0
}

impl Default for PowerConfig {
    fn default() -> Self {
        Self {
            mode: PowerMode::Relay,
            require_refresh: true,
            default_timeout_ms: default_power_timeout(),
            publish_period_ms: default_publish(),
        }
    }
}

/// `[drive]`: the dynamics every simulated drive shares.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveDynamics {
    /// Time constant of the velocity (CSV) / position (CSP) lag (ms).
    #[serde(default = "default_tau")]
    pub tau_ms: f64,
    /// Quick-stop and fault-reaction deceleration (m/s^2 or rad/s^2).
    #[serde(default = "default_decel")]
    pub quick_stop_decel: f64,
    /// Target-reached window in CSV (m/s or rad/s).
    #[serde(default = "default_vwin")]
    pub velocity_window: f64,
    /// Target-reached window in CSP (m or rad).
    #[serde(default = "default_pwin")]
    pub position_window: f64,
}

fn default_tau() -> f64 {
    10.0
}
fn default_decel() -> f64 {
    20.0
}
fn default_vwin() -> f64 {
    0.01
}
fn default_pwin() -> f64 {
    0.001
}

impl Default for DriveDynamics {
    fn default() -> Self {
        Self {
            tau_ms: default_tau(),
            quick_stop_decel: default_decel(),
            velocity_window: default_vwin(),
            position_window: default_pwin(),
        }
    }
}

/// `[tactile]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TactileSimConfig {
    /// Send the module's frames at all.
    #[serde(default = "yes")]
    pub enabled: bool,
    /// One reading every this many exchanges (the paper: < 4 ms; 4 exchanges = 4 ms).
    #[serde(default = "default_period")]
    pub period_exchanges: u32,
    /// Overrides the module's `sensor.noise_std_n` (N); absent: the module's value.
    #[serde(default)]
    pub noise_std_n: Option<f64>,
}

fn default_period() -> u32 {
    4
}

impl Default for TactileSimConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            period_exchanges: default_period(),
            noise_std_n: None,
        }
    }
}

/// `[faults]`: faults injected from the start (SimControl changes them at run time).
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct FaultConfig {
    /// Probability that a CAN frame is dropped.
    #[serde(default)]
    pub can_drop: f64,
    /// Probability that one byte of a CAN frame is corrupted.
    #[serde(default)]
    pub can_corrupt: f64,
    /// The module sends nothing.
    #[serde(default)]
    pub can_stall: bool,
    /// Drives (bus positions) in fault from the start.
    #[serde(default)]
    pub drive_fault: Vec<usize>,
}

/// The band of the scene file.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BandConfig {
    /// The obstacle is there at start (SimControl OBSTACLE toggles it).
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Horizontal position (x_b, y_b) of the vertical band, world frame (m).
    pub position: [f64; 2],
    /// Lower end (m).
    pub z_min: f64,
    /// Upper end (m).
    pub z_max: f64,
    /// Horizontal stiffness at the contact point c_p (N/m); the paper: ~60.
    #[serde(default = "default_cp")]
    pub stiffness_n_per_m: f64,
    /// Damping of the deflection rate (N s/m), default 0.
    #[serde(default)]
    pub damping_n_s_per_m: f64,
    /// Constant force added while in contact (N), default 0 (c_p already holds the
    /// pretension's lateral stiffness).
    #[serde(default)]
    pub pretension_n: f64,
}

fn default_cp() -> f64 {
    60.0
}

/// The cover's collision shape: a cylinder around the module frame's x axis.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoverShape {
    /// The module frame in the URDF.
    #[serde(default = "default_cover_link")]
    pub link: String,
    /// Radius (m): half the cover's 0.10 m across (config/tactile/link4.toml).
    #[serde(default = "default_radius")]
    pub radius_m: f64,
    /// Half length along x (m): half the cover's 0.20 m.
    #[serde(default = "default_half_length")]
    pub half_length_m: f64,
}

fn default_cover_link() -> String {
    "tactile_link4".into()
}
fn default_radius() -> f64 {
    0.05
}
fn default_half_length() -> f64 {
    0.10
}

impl Default for CoverShape {
    fn default() -> Self {
        Self {
            link: default_cover_link(),
            radius_m: default_radius(),
            half_length_m: default_half_length(),
        }
    }
}

/// `config/scenes/*.toml`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneConfig {
    /// The elastic band (it touches the cover of the sim file's `tactile_module`).
    pub band: BandConfig,
    /// The cover's collision shape.
    #[serde(default)]
    pub cover: CoverShape,
    /// Further tactile modules, each with its own cover and band (several contacts at once,
    /// Sec. IV-F); module ids 1, 2, ... in this order (the first module is 0).
    #[serde(default)]
    pub contacts: Vec<ExtraContact>,
}

/// One `[[contacts]]` entry of a scene: a further tactile module, its cover and its band.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtraContact {
    /// The module file (shared with that module's tactile stage), relative to the base.
    pub module: PathBuf,
    /// The band that touches this cover.
    pub band: BandConfig,
    /// This cover's collision shape (`link` = the module's frame).
    pub cover: CoverShape,
}

/// Reads the drive table with the drive contract's loader (validated, in bus order): the
/// ethercat stage reads the same file with the same function, so both sides agree.
pub fn load_drive_table(path: &Path) -> Result<Vec<DriveConfig>, ConfigError> {
    touchplan_drive::load_drives(path).map_err(|e| ConfigError::Drives(Box::new(e)))
}

/// The file `config/sim/*.toml` as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimFile {
    /// The robot's URDF.
    pub robot: PathBuf,
    /// Base link of the chain.
    #[serde(default = "default_base")]
    pub base_link: String,
    /// Tip link of the chain.
    #[serde(default = "default_tip")]
    pub tip_link: String,
    /// The drive table shared with the ethercat stage.
    pub drives: PathBuf,
    /// The tactile module shared with the tactile stage.
    pub tactile_module: PathBuf,
    /// The scene.
    pub scene: PathBuf,
    /// Seed of every random draw (sensor noise, CAN faults); `--seed` overrides.
    #[serde(default)]
    pub seed: u64,
    /// Joint positions at start, in chain order (m, rad); absent: the middle of the limits.
    #[serde(default)]
    pub initial_q: Option<Vec<f64>>,
    /// Drive dynamics.
    #[serde(default)]
    pub drive: DriveDynamics,
    /// Tactile module simulation.
    #[serde(default)]
    pub tactile: TactileSimConfig,
    /// Power relay.
    #[serde(default)]
    pub power: PowerConfig,
    /// Faults at start.
    #[serde(default)]
    pub faults: FaultConfig,
}

fn default_base() -> String {
    "base_link".into()
}
fn default_tip() -> String {
    "tool0".into()
}

/// Everything the simulator needs, loaded and validated.
#[derive(Debug, Clone)]
pub struct SimConfig {
    /// The sim file.
    pub file: SimFile,
    /// Where it was read from.
    pub path: PathBuf,
    /// The robot model.
    pub chain: touchplan_kinematics::Chain,
    /// The drive table, in bus order.
    pub drives: Vec<DriveConfig>,
    /// The tactile module (module id 0).
    pub module: touchplan_tactile::Module,
    /// The modules of the scene's `[[contacts]]` (module ids 1, 2, ...).
    pub extra_modules: Vec<touchplan_tactile::Module>,
    /// The scene.
    pub scene: SceneConfig,
}

impl SimConfig {
    /// Every tactile module of the scene, by module id (the sim file's first).
    pub fn modules(&self) -> Vec<touchplan_tactile::Module> {
        std::iter::once(self.module.clone())
            .chain(self.extra_modules.iter().cloned())
            .collect()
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
        let text = read(path)?;
        let file: SimFile = parse(path, &text)?;
        Self::from_file(file, path, base.as_ref())
    }

    /// Validates a parsed sim file and loads what it names.
    pub fn from_file(file: SimFile, path: &Path, base: &Path) -> Result<Self, ConfigError> {
        let at = |p: &Path| {
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                base.join(p)
            }
        };
        let d = &file.drive;
        for (key, v, min) in [
            ("drive.tau_ms", d.tau_ms, 0.0),
            (
                "drive.quick_stop_decel",
                d.quick_stop_decel,
                f64::MIN_POSITIVE,
            ),
            ("drive.velocity_window", d.velocity_window, 0.0),
            ("drive.position_window", d.position_window, 0.0),
            (
                "power.default_timeout_ms",
                file.power.default_timeout_ms,
                f64::MIN_POSITIVE,
            ),
            (
                "power.publish_period_ms",
                file.power.publish_period_ms,
                f64::MIN_POSITIVE,
            ),
        ] {
            if !(v.is_finite() && v >= min) {
                return Err(invalid(path, key, format!("must be finite and >= {min}")));
            }
        }
        if file.tactile.period_exchanges == 0 {
            return Err(invalid(path, "tactile.period_exchanges", "must be >= 1"));
        }
        if let Some(n) = file.tactile.noise_std_n
            && !(n.is_finite() && n >= 0.0)
        {
            return Err(invalid(
                path,
                "tactile.noise_std_n",
                "must be finite and >= 0",
            ));
        }
        for (key, p) in [
            ("faults.can_drop", file.faults.can_drop),
            ("faults.can_corrupt", file.faults.can_corrupt),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(invalid(path, key, "a probability in 0..=1"));
            }
        }

        let urdf = at(&file.robot);
        let chain =
            touchplan_kinematics::Chain::from_urdf_file(&urdf, &file.base_link, &file.tip_link)
                .map_err(|source| ConfigError::Robot {
                    file: urdf.clone(),
                    source: Box::new(source),
                })?;
        let drives_path = at(&file.drives);
        let drives = load_drive_table(&drives_path)?;
        for (i, dr) in drives.iter().enumerate() {
            if chain.joint_index(&dr.joint).is_none() {
                return Err(invalid(
                    &drives_path,
                    format!("drive[{i}].joint"),
                    format!(
                        "{:?} is not an actuated joint of {}",
                        dr.joint,
                        urdf.display()
                    ),
                ));
            }
            if drives[..i].iter().any(|o| o.joint == dr.joint) {
                return Err(invalid(
                    &drives_path,
                    format!("drive[{i}].joint"),
                    format!("{:?} has two drives", dr.joint),
                ));
            }
        }
        if let Some(&bad) = file.faults.drive_fault.iter().find(|&&i| i >= drives.len()) {
            return Err(invalid(
                path,
                "faults.drive_fault",
                format!("drive {bad} does not exist ({} drives)", drives.len()),
            ));
        }
        if let Some(q) = &file.initial_q {
            if q.len() != chain.dof() {
                return Err(invalid(
                    path,
                    "initial_q",
                    format!("{} values for {} joints", q.len(), chain.dof()),
                ));
            }
            for (i, (&v, j)) in q.iter().zip(chain.joints()).enumerate() {
                if !(v.is_finite() && v >= j.lower && v <= j.upper) {
                    return Err(invalid(
                        path,
                        format!("initial_q[{i}]"),
                        format!("{v} is outside {} limits {}..{}", j.name, j.lower, j.upper),
                    ));
                }
            }
        }

        let module = touchplan_tactile::Module::load(&at(&file.tactile_module))
            .map_err(|e| ConfigError::Tactile(Box::new(e)))?;

        let scene_path = at(&file.scene);
        let scene: SceneConfig = parse(&scene_path, &read(&scene_path)?)?;
        let check = |prefix: &str, b: &BandConfig, cover: &CoverShape| {
            let finite = b.position.iter().all(|v| v.is_finite())
                && b.z_min.is_finite()
                && b.z_max.is_finite();
            if !finite || b.z_min >= b.z_max {
                return Err(invalid(
                    &scene_path,
                    format!("{prefix}band"),
                    "position, z_min, z_max must be finite with z_min < z_max",
                ));
            }
            for (key, v) in [
                ("band.stiffness_n_per_m", b.stiffness_n_per_m),
                ("band.damping_n_s_per_m", b.damping_n_s_per_m),
                ("band.pretension_n", b.pretension_n),
                ("cover.radius_m", cover.radius_m),
                ("cover.half_length_m", cover.half_length_m),
            ] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(invalid(
                        &scene_path,
                        format!("{prefix}{key}"),
                        "must be finite and >= 0",
                    ));
                }
            }
            if chain.link(&cover.link).is_none() {
                return Err(invalid(
                    &scene_path,
                    format!("{prefix}cover.link"),
                    format!("no link {:?} in {}", cover.link, urdf.display()),
                ));
            }
            Ok(())
        };
        check("", &scene.band, &scene.cover)?;
        if scene.contacts.len() + 1 > touchplan_ipc::MAX_CONTACTS {
            return Err(invalid(
                &scene_path,
                "contacts",
                format!(
                    "at most {} further contacts (MAX_CONTACTS modules in all)",
                    touchplan_ipc::MAX_CONTACTS - 1
                ),
            ));
        }
        let mut extra_modules = Vec::with_capacity(scene.contacts.len());
        let mut ids: Vec<u32> = module.wire_format().ids().to_vec();
        for (i, c) in scene.contacts.iter().enumerate() {
            let prefix = format!("contacts[{i}].");
            check(&prefix, &c.band, &c.cover)?;
            let m = touchplan_tactile::Module::load(&at(&c.module))
                .map_err(|e| ConfigError::Tactile(Box::new(e)))?;
            if m.config().frame != c.cover.link {
                return Err(invalid(
                    &scene_path,
                    format!("{prefix}cover.link"),
                    format!(
                        "{:?} is not the frame of {} ({:?})",
                        c.cover.link,
                        c.module.display(),
                        m.config().frame
                    ),
                ));
            }
            for id in m.wire_format().ids() {
                if ids.contains(&id) {
                    return Err(invalid(
                        &scene_path,
                        format!("{prefix}module"),
                        format!(
                            "{}: CAN id {id:#x} is already used by another module",
                            c.module.display()
                        ),
                    ));
                }
                ids.push(id);
            }
            extra_modules.push(m);
        }
        Ok(Self {
            file,
            path: path.to_path_buf(),
            chain,
            drives,
            module,
            extra_modules,
            scene,
        })
    }
}
