//! The module description file (`config/tactile/link4.toml`) and its loader.
//!
//! The same file is read by the tactile stage (to decode and compute the wrench) and by the
//! simulator (to synthesize the sensor forces), so both agree on geometry and calibration.
//! [`ModuleConfig`] is the file as written; [`Module::load`](crate::Module::load) parses and
//! validates it into a [`Module`](crate::Module). Every error names the file, the key and
//! the reason.

use std::path::Path;

use serde::Deserialize;

/// An error in a module file: which file, which key, and why.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Read {
        /// The file.
        file: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A key is missing, unknown, of the wrong type, or has an invalid value.
    #[error("{file}: key `{key}`: {reason}")]
    Invalid {
        /// The file (or `<memory>`).
        file: String,
        /// Dotted key path, e.g. `sensors[3].axis`.
        key: String,
        /// What is wrong.
        reason: String,
    },
}

impl ConfigError {
    pub(crate) fn invalid(file: &str, key: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid {
            file: file.to_owned(),
            key: key.into(),
            reason: reason.into(),
        }
    }
}

/// The whole module file.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModuleConfig {
    /// The URDF frame the module frame coincides with (`tactile_link4`).
    pub frame: String,
    /// Gravity in the world frame, m/s^2 (default `[0, 0, -9.81]`).
    #[serde(default = "default_gravity")]
    pub gravity: [f64; 3],
    /// Bus parameters.
    pub can: CanConfig,
    /// AD converter.
    pub adc: AdcConfig,
    /// Properties common to the 8 one-axis force sensors.
    pub sensor: SensorConfig,
    /// The rigid cover carried by the sensors.
    pub cover: CoverConfig,
    /// Which point downstream stages use as the contact point.
    #[serde(default)]
    pub contact: ContactConfig,
    /// Exactly 8 sensors: position, axis, calibration, preload.
    pub sensors: Vec<SensorEntry>,
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}

/// `[can]`: interface and frame identifiers.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanConfig {
    /// SocketCAN interface name on target (e.g. `can0`).
    pub interface: String,
    /// Identifiers of frame A (sensors 0..=3) and frame B (sensors 4..=7).
    pub ids: [u32; 2],
    /// The module's send cycle in ms (paper: < 4 ms).
    pub cycle_ms: f64,
    /// A reading older than this is stale (e.g. 3 missed cycles = 12 ms).
    pub max_age_ms: f64,
}

/// `[adc]`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdcConfig {
    /// Resolution in bits (at most 12, the wire format's field width).
    pub bits: u8,
}

/// `[sensor]`: common to all 8 sensors (Honeywell FSS020WNGXS in the paper).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorConfig {
    /// Free text, e.g. the part number.
    #[serde(default)]
    pub model: String,
    /// Measuring range 0..range_n in N (compression only).
    pub range_n: f64,
    /// Nominal sensitivity of sensor + ADC; each sensor's gain must be within 20 % of its inverse.
    pub counts_per_newton: f64,
    /// A sensor force within this margin of 0 or of `range_n` is flagged saturated.
    pub saturation_margin_n: f64,
    /// Standard deviation of the sensor noise in N (used by the simulator).
    #[serde(default)]
    pub noise_std_n: f64,
}

/// `[cover]`: what the sensors carry besides the external load, and its shape (for eq. (7)).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoverConfig {
    /// Mass of the cover and outer frame in kg.
    pub mass_kg: f64,
    /// Its centre of mass in the module frame, m.
    pub com: [f64; 3],
    /// The outer surface, for the contact point of eq. (7): `none` (default), `cylinder` (around
    /// the module's x axis: `radius_m`, `half_length_m`) or `box` (`half_extents_m`).
    #[serde(default)]
    pub shape: CoverShapeKind,
    /// Cylinder radius, m.
    #[serde(default)]
    pub radius_m: Option<f64>,
    /// Cylinder half length along x, m.
    #[serde(default)]
    pub half_length_m: Option<f64>,
    /// Box half extents along x, y, z, m.
    #[serde(default)]
    pub half_extents_m: Option<[f64; 3]>,
}

/// The cover's shape kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CoverShapeKind {
    /// Not described: eq. (7) is not available.
    #[default]
    None,
    /// A cylinder around the module's x axis.
    Cylinder,
    /// A box with the module's axes, centred at O.
    Box,
}

/// How the contact point handed downstream is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ContactMode {
    /// Always `point` (the paper: the centre of link 4).
    #[default]
    Fixed,
    /// The line point r_hat of eq. (5) when the force is large enough, else `point`.
    LinePoint,
    /// The point on the cover of eq. (7) where the module resolves it, else `point`.
    Cover,
}

/// `[contact]`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactConfig {
    /// Fixed or line point.
    #[serde(default)]
    pub mode: ContactMode,
    /// The fixed contact point in the module frame, m (default: the origin, centre of link 4).
    #[serde(default)]
    pub point: [f64; 3],
    /// Below this force magnitude (N) the line of action, eq. (5), is not computed.
    #[serde(default = "default_min_line_force")]
    pub min_line_force_n: f64,
    /// Eq. (7): below this force magnitude (N) the point on the cover is not resolved.
    #[serde(default = "default_min_point_force")]
    pub min_point_force_n: f64,
    /// Eq. (7): largest pitch `|tau . F_hat| / |F|` of a wrench taken as a single force (m).
    #[serde(default = "default_max_pitch")]
    pub max_pitch_m: f64,
    /// Eq. (7): largest angle between the force and the inward normal at the point (deg).
    #[serde(default = "default_max_normal_angle")]
    pub max_normal_angle_deg: f64,
}

fn default_min_line_force() -> f64 {
    0.2
}
fn default_min_point_force() -> f64 {
    1.0
}
fn default_max_pitch() -> f64 {
    0.005
}
fn default_max_normal_angle() -> f64 {
    60.0
}

impl Default for ContactConfig {
    fn default() -> Self {
        Self {
            mode: ContactMode::Fixed,
            point: [0.0; 3],
            min_line_force_n: default_min_line_force(),
            min_point_force_n: default_min_point_force(),
            max_pitch_m: default_max_pitch(),
            max_normal_angle_deg: default_max_normal_angle(),
        }
    }
}

/// One `[[sensors]]` entry.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorEntry {
    /// Free text label.
    #[serde(default)]
    pub name: String,
    /// r_i: the point where the sensor acts on the cover, module frame, m.
    pub position: [f64; 3],
    /// n_i: unit vector; the direction of the cover's force on the sensor that compresses it.
    pub axis: [f64; 3],
    /// ADC count at 0 N.
    pub offset_counts: f64,
    /// N per count.
    pub gain_n_per_count: f64,
    /// Assembly preload in N (compression at rest without gravity).
    pub preload_n: f64,
}

impl ModuleConfig {
    /// Parses TOML text; `file` only names the source in errors. Does not validate values
    /// (see [`Module::from_config`](crate::Module::from_config)).
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        let de = toml::Deserializer::parse(text)
            .map_err(|e| ConfigError::invalid(file, "(document)", describe_toml(text, &e)))?;
        serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            let key = if path == "." || path.is_empty() {
                "(document)".to_owned()
            } else {
                path
            };
            ConfigError::invalid(file, key, describe_toml(text, e.inner()))
        })
    }

    /// Reads and parses a file (no validation).
    pub fn read(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: file.clone(),
            source,
        })?;
        Self::from_toml_str(&text, &file)
    }
}

/// The toml message plus the line and column of the span, when there is one.
fn describe_toml(text: &str, e: &toml::de::Error) -> String {
    let msg = e.message().trim().to_owned();
    match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let col = before.rsplit('\n').next().map_or(0, str::len) + 1;
            format!("{msg} (line {line}, column {col})")
        }
        None => msg,
    }
}
