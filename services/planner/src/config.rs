//! [`PlannerConfig`]: the planner's parameters, read from TOML, defaults = the paper's
//! section V values.
//!
//! Every table rejects unknown keys. [`PlannerConfig::load`] reports errors with the file, the
//! key and the reason; [`PlannerConfig::validate`] checks ranges (`T > 0`, `c > 0`, `d >= 0`,
//! ...). Names that need the robot model (joint names in `rmrc.weights`, link names) are checked
//! by [`crate::Planner::new`]. `config/planner/default.toml` is the commented reference.
//!
//! ```
//! use touchplan_planner::config::{ControllerKind, PlannerConfig};
//! let cfg = PlannerConfig::from_toml_str("controller = \"gradient\"\n[contact]\nepsilon_e = 0.5\n", "inline").unwrap();
//! assert_eq!(cfg.controller, ControllerKind::Gradient);
//! assert_eq!(cfg.contact.epsilon_e, 0.5);
//! assert_eq!(cfg.contact.time_constant, 0.1837); // untouched default
//! let err = PlannerConfig::from_toml_str("[contact]\ntime_constant = -1.0\n", "inline").unwrap_err();
//! assert!(err.to_string().contains("contact.time_constant"));
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::costs::JointLimitKind;
use crate::feedback::{ControllerSettings, Feedforward, SecondOrder, Transition};
use crate::rmrc::Damping;

/// Which planner runs (section V compares the first three).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    /// Eq. (8) only: RMRC with the secondary costs, no tactile feedback.
    Baseline,
    /// Eq. (14): the elastic potential added to the nullspace gradient.
    Gradient,
    /// Eq. (31) with the extensions of IV-E: feedback in the nullspace.
    #[default]
    Nullspace,
    /// The same law with `k_t`: feedback through the task-space input (leaves the path).
    Taskspace,
    /// The same law with `k_j`: feedback through the joint-space input (leaves the path).
    Jointspace,
    /// The nullspace law plus a bounded task-space relaxation where the nullspace runs out.
    Combined,
}

impl ControllerKind {
    /// Lower-case name as in the config file.
    pub fn name(self) -> &'static str {
        match self {
            Self::Baseline => "baseline",
            Self::Gradient => "gradient",
            Self::Nullspace => "nullspace",
            Self::Taskspace => "taskspace",
            Self::Jointspace => "jointspace",
            Self::Combined => "combined",
        }
    }
}

/// `[rmrc]`: eq. (8).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RmrcConfig {
    /// Drift-compensation gain `beta`, 1/s.
    pub beta: f64,
    /// Gradient gain `alpha` of the nullspace term.
    pub alpha: f64,
    /// Diagonal of `W` by joint name; joints not named get 1.
    pub weights: BTreeMap<String, f64>,
    /// Damping switched in below this smallest singular value of `J W^-1/2` (m).
    pub damping_threshold: f64,
    /// Damping `lambda_max` at the singularity (m).
    pub damping_max: f64,
}

impl Default for RmrcConfig {
    fn default() -> Self {
        Self {
            beta: 10.0,
            alpha: 0.05,
            weights: BTreeMap::new(),
            damping_threshold: Damping::default().threshold,
            damping_max: Damping::default().lambda_max,
        }
    }
}

/// Feedforward variant in the config file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeedforwardMode {
    /// No feedforward.
    Off,
    /// Only while in contact (plain eq. (31)).
    ContactOnly,
    /// Continuous feedforward compensation (IV-E.1).
    Continuous,
}

/// `[contact]`: eqs. (28)-(31) and the gradient weight of (10).
///
/// The force threshold `F_th` of eq. (35) is not here: the filter stage applies eq. (35)
/// (`touchplan_filter::threshold`, key `[filter] threshold_n`) and the planner uses the `F_p`
/// it publishes. The old key `contact.force_threshold` is refused with an error saying so
/// ([`REMOVED_KEYS`]).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactConfig {
    /// Design stiffness `c`, N/m.
    pub stiffness: f64,
    /// Time constant `T`, s.
    pub time_constant: f64,
    /// Damping factor `d`.
    pub damping: f64,
    /// Weight `eps_e` of the elastic potential, eq. (10).
    pub epsilon_e: f64,
    /// Guard of `1/k` for `k -> 0`: `k / (k^2 + k_min^2)`, m^2.
    pub k_min: f64,
    /// Feedforward variant.
    pub feedforward: FeedforwardMode,
}

impl Default for ContactConfig {
    fn default() -> Self {
        let s = SecondOrder::default();
        Self {
            stiffness: s.c,
            time_constant: s.t,
            damping: s.d,
            epsilon_e: 1.0,
            k_min: 1e-3,
            feedforward: FeedforwardMode::Continuous,
        }
    }
}

/// Transition mode in the config file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TransitionMode {
    /// Keep the integrator after the contact (no transition handling).
    Hold,
    /// Fixed `T_t`.
    Fixed,
    /// `T_t` from the contact-point velocity, eq. (34).
    Distance,
}

/// `[transition]`: integral transition, eqs. (32)-(34).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TransitionConfig {
    /// Mode.
    pub mode: TransitionMode,
    /// `d_t`, m (distance mode).
    pub d_t: f64,
    /// `T_t,max`, s (distance mode).
    pub t_t_max: f64,
    /// Lower bound of `T_t`, s (distance mode).
    pub t_t_min: f64,
    /// `T_t`, s (fixed mode).
    pub t_t_fixed: f64,
}

impl Default for TransitionConfig {
    fn default() -> Self {
        Self {
            mode: TransitionMode::Distance,
            d_t: 0.05,
            t_t_max: 1.0,
            t_t_min: 0.01,
            t_t_fixed: 0.5,
        }
    }
}

/// `[limiter]`: nullspace velocity limitation (IV-E.3).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimiterConfig {
    /// On or off.
    pub enabled: bool,
    /// Limit for prismatic joints, m/s.
    pub prismatic: f64,
    /// Limit for revolute joints, rad/s.
    pub revolute: f64,
}

impl Default for LimiterConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            prismatic: 2.0,
            revolute: 2.0,
        }
    }
}

/// `[combined]`: the nullspace controller plus a bounded task-space relaxation where the
/// nullspace runs out ([`crate::combined`]).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CombinedConfig {
    /// `F_lim`: the force (after the threshold (35)) the task space holds the contact at or
    /// below, N.
    pub force_limit: f64,
    /// `T_r`: time constant of the excess force's decay, s.
    pub time_constant: f64,
    /// `F_on`: the task-space input ramps in from `F_p = 0` to this force, N.
    pub onset_force: f64,
    /// `d_max`: the largest deviation of the end effector from its path, m.
    pub max_deviation: f64,
}

impl Default for CombinedConfig {
    fn default() -> Self {
        let r = crate::combined::Relaxation::default();
        Self {
            force_limit: r.force_limit,
            time_constant: r.time_constant,
            onset_force: r.onset,
            max_deviation: r.max_deviation,
        }
    }
}

impl CombinedConfig {
    /// The relaxation parameters.
    pub fn relaxation(&self) -> crate::combined::Relaxation {
        crate::combined::Relaxation {
            force_limit: self.force_limit,
            time_constant: self.time_constant,
            onset: self.onset_force,
            max_deviation: self.max_deviation,
        }
    }
}

/// `[stiffness]`: online estimation of the contact stiffness `c` ([`crate::stiffness`]).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StiffnessConfig {
    /// Forgetting factor per cycle (memory about `1 ms / (1 - forgetting)`).
    pub forgetting: f64,
    /// Smallest `|F_p|` that goes into the estimate, N.
    pub min_force: f64,
    /// Smallest weighted standard deviation of the contact displacement for a valid estimate, m.
    pub min_excitation: f64,
    /// Largest estimated standard deviation of `c`, relative, for a valid estimate.
    pub max_relative_std: f64,
    /// Smallest number of samples of a contact for a valid estimate.
    pub min_samples: u32,
    /// Plausible range of `c`, N/m.
    pub c_min: f64,
    /// Plausible range of `c`, N/m.
    pub c_max: f64,
    /// A contact after a gap longer than this starts a new estimate, s.
    pub reset_gap_s: f64,
    /// Samples with the contact point slower than this along the force do not go in, m/s.
    pub min_speed: f64,
    /// The first samples of a contact, this long, do not go in (the low-pass settles), s.
    pub settle_s: f64,
    /// Use a valid estimate as `c` in the controllers' gains (eq. (31)) instead of
    /// `contact.stiffness`.
    pub use_for_gains: bool,
    /// The filter stage's low-pass, applied to the contact point's position so that it lags
    /// like the force (config/filter/default.toml): kind.
    pub filter: touchplan_filter::FilterKind,
    /// Its order.
    pub filter_order: usize,
    /// Its cutoff, Hz (sampled at 1 kHz).
    pub filter_cutoff_hz: f64,
}

impl Default for StiffnessConfig {
    fn default() -> Self {
        let s = crate::stiffness::StiffnessSettings::default();
        let f = touchplan_filter::FilterSpec::paper();
        Self {
            forgetting: s.forgetting,
            min_force: s.min_force,
            min_excitation: s.min_excitation,
            max_relative_std: s.max_relative_std,
            min_samples: s.min_samples,
            c_min: s.c_min,
            c_max: s.c_max,
            reset_gap_s: s.reset_gap_s,
            min_speed: s.min_speed,
            settle_s: s.settle_s,
            use_for_gains: false,
            filter: f.kind,
            filter_order: f.order,
            filter_cutoff_hz: f.cutoff_hz,
        }
    }
}

impl StiffnessConfig {
    /// The estimator's settings.
    pub fn settings(&self) -> crate::stiffness::StiffnessSettings {
        crate::stiffness::StiffnessSettings {
            forgetting: self.forgetting,
            min_force: self.min_force,
            min_excitation: self.min_excitation,
            max_relative_std: self.max_relative_std,
            min_samples: self.min_samples,
            c_min: self.c_min,
            c_max: self.c_max,
            reset_gap_s: self.reset_gap_s,
            min_speed: self.min_speed,
            settle_s: self.settle_s,
        }
    }

    /// The position filter's specification (at the planner's 1 kHz).
    pub fn filter_spec(&self) -> touchplan_filter::FilterSpec {
        touchplan_filter::FilterSpec::new(
            self.filter,
            self.filter_order,
            self.filter_cutoff_hz,
            1000.0,
        )
    }
}

/// A robot collision body in `[[costs.bodies]]`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyConfig {
    /// Link (frame) name.
    pub link: String,
    /// Segment start in the link frame, m.
    pub a: [f64; 3],
    /// Segment end (omit for a sphere at `a`), m.
    #[serde(default)]
    pub b: Option<[f64; 3]>,
    /// Radius, m.
    pub radius: f64,
}

/// Joint-limit cost kind in the config file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointLimitMode {
    /// Liegeois' distance to mid-range.
    MidRange,
    /// Barrier growing at the limits.
    Barrier,
}

impl From<JointLimitMode> for JointLimitKind {
    fn from(m: JointLimitMode) -> Self {
        match m {
            JointLimitMode::MidRange => JointLimitKind::MidRange,
            JointLimitMode::Barrier => JointLimitKind::Barrier,
        }
    }
}

/// `[costs]`: eq. (9).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CostsConfig {
    /// `eps_lim`.
    pub epsilon_lim: f64,
    /// Joint-limit cost.
    pub joint_limit: JointLimitMode,
    /// `eps_coll`.
    pub epsilon_coll: f64,
    /// Activation distance `d_act` of the collision cost, m.
    pub activation_distance: f64,
    /// Robot collision bodies (capsules/spheres on links).
    pub bodies: Vec<BodyConfig>,
}

impl Default for CostsConfig {
    fn default() -> Self {
        Self {
            epsilon_lim: 1.0,
            joint_limit: JointLimitMode::MidRange,
            epsilon_coll: 1.0,
            activation_distance: 0.1,
            bodies: Vec::new(),
        }
    }
}

/// A sphere obstacle in `[[scene.spheres]]`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereConfig {
    /// Centre (world frame), m.
    pub center: [f64; 3],
    /// Radius, m.
    pub radius: f64,
}

/// A capsule obstacle in `[[scene.capsules]]`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CapsuleConfig {
    /// Segment start (world frame), m.
    pub a: [f64; 3],
    /// Segment end, m.
    pub b: [f64; 3],
    /// Radius, m.
    pub radius: f64,
}

/// `[scene]`: known obstacles for the collision cost.
#[derive(Clone, Debug, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SceneConfig {
    /// Spheres.
    pub spheres: Vec<SphereConfig>,
    /// Capsules.
    pub capsules: Vec<CapsuleConfig>,
}

/// `[trajectory]`: task-space path and timing.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrajectoryConfig {
    /// Peak speed along a segment, m/s.
    pub max_speed: f64,
    /// Peak acceleration along a segment, m/s^2.
    pub max_accel: f64,
    /// Waypoints (world frame) to follow after start; empty = hold the start position.
    pub waypoints: Vec<[f64; 3]>,
    /// Optional explicit duration per waypoint, s (empty = from the limits).
    pub durations: Vec<f64>,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        Self {
            max_speed: 0.1,
            max_accel: 0.5,
            waypoints: Vec::new(),
            durations: Vec::new(),
        }
    }
}

/// `[goal]`: what a task-space goal may ask (a goal is refused whole otherwise, with its reason
/// in `planner/status`).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GoalConfig {
    /// Lower corner of the workspace box, world frame (m); default: the chain's reach around
    /// the base, with z >= 0 (the mounting plane).
    pub workspace_min: Option<[f64; 3]>,
    /// Upper corner of the workspace box, world frame (m); default: the chain's reach.
    pub workspace_max: Option<[f64; 3]>,
    /// How close a way-point or the straight path to it may come to the robot's fixed collision
    /// geometry (the URDF `<collision>` of the links before the first joint), m.
    pub clearance: f64,
}

impl Default for GoalConfig {
    fn default() -> Self {
        Self {
            workspace_min: None,
            workspace_max: None,
            clearance: 0.02,
        }
    }
}

/// A contact slot in `[[contacts]]`: one controller instance per contact link.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSlotConfig {
    /// Link (frame) carrying the tactile module.
    pub link: String,
    /// Contact point `r_p` in that frame, m (the paper: the centre of link 4).
    #[serde(default)]
    pub point: [f64; 3],
    /// Take the contact point the tactile module reports each cycle (eq. (7) on the cover where
    /// it resolves it, else the module's fixed point) instead of `point`.
    #[serde(default)]
    pub point_from_sensor: bool,
}

/// `[safety]`: output guards.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Scale the whole commanded joint velocity to the model's joint velocity limits (keeps the
    /// direction).
    pub scale_to_velocity_limits: bool,
    /// Largest accepted `dt`, s; a larger or non-positive `dt` commands zero velocity.
    pub max_dt: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            scale_to_velocity_limits: true,
            max_dt: 0.05,
        }
    }
}

/// The planner's configuration (see `config/planner/default.toml`).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// Which planner runs.
    pub controller: ControllerKind,
    /// Eq. (8).
    pub rmrc: RmrcConfig,
    /// Contact controller.
    pub contact: ContactConfig,
    /// Integral transition.
    pub transition: TransitionConfig,
    /// Nullspace velocity limitation.
    pub limiter: LimiterConfig,
    /// Combined controller.
    pub combined: CombinedConfig,
    /// Online stiffness estimation.
    pub stiffness: StiffnessConfig,
    /// Secondary costs.
    pub costs: CostsConfig,
    /// Obstacles.
    pub scene: SceneConfig,
    /// Trajectory.
    pub trajectory: TrajectoryConfig,
    /// What a goal may ask.
    pub goal: GoalConfig,
    /// Contact slots (at most [`crate::MAX_CONTACTS`]).
    pub contacts: Vec<ContactSlotConfig>,
    /// Output guards.
    pub safety: SafetyConfig,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            controller: ControllerKind::default(),
            rmrc: RmrcConfig::default(),
            contact: ContactConfig::default(),
            transition: TransitionConfig::default(),
            limiter: LimiterConfig::default(),
            combined: CombinedConfig::default(),
            stiffness: StiffnessConfig::default(),
            costs: CostsConfig::default(),
            scene: SceneConfig::default(),
            trajectory: TrajectoryConfig::default(),
            goal: GoalConfig::default(),
            contacts: vec![ContactSlotConfig {
                link: "tactile_link4".into(),
                point: [0.0; 3],
                point_from_sensor: false,
            }],
            safety: SafetyConfig::default(),
        }
    }
}

/// Keys that were removed, as `(table, key, what to do instead)`: refused with that message
/// rather than the parser's "unknown field".
pub const REMOVED_KEYS: &[(&str, &str, &str)] = &[(
    "contact",
    "force_threshold",
    "removed: F_th of eq. (35) is the filter stage's `[filter] threshold_n` \
     (config/filter/default.toml); the filter applies eq. (35) and the planner uses its F_p",
)];

/// A configuration error, naming the file, the key and the reason.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Read {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// TOML syntax error, unknown key or wrong type (the message names the key and line).
    #[error("{origin}: {message}")]
    Parse {
        /// File (or other origin).
        origin: String,
        /// The parser's message.
        message: String,
    },
    /// A value out of range.
    #[error("{origin}: {key}: {reason}")]
    Invalid {
        /// File (or other origin).
        origin: String,
        /// Dotted key.
        key: String,
        /// Why.
        reason: String,
    },
}

impl PlannerConfig {
    /// Reads and validates a TOML file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses and validates TOML text; `origin` names it in errors. A key of
    /// [`REMOVED_KEYS`] is an error that names its replacement.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        if let Ok(table) = text.parse::<toml::Table>() {
            for (table_name, key, reason) in REMOVED_KEYS {
                let found = table
                    .get(*table_name)
                    .and_then(|t| t.as_table())
                    .is_some_and(|t| t.contains_key(*key));
                if found {
                    return Err(ConfigError::Invalid {
                        origin: origin.to_string(),
                        key: format!("{table_name}.{key}"),
                        reason: (*reason).to_string(),
                    });
                }
            }
        }
        let cfg: PlannerConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        cfg.validate()
            .map_err(|(key, reason)| ConfigError::Invalid {
                origin: origin.to_string(),
                key,
                reason,
            })?;
        Ok(cfg)
    }

    /// Range checks; `Err((dotted key, reason))` for the first violation.
    pub fn validate(&self) -> Result<(), (String, String)> {
        fn positive(key: &str, v: f64) -> Result<(), (String, String)> {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err((key.into(), format!("must be positive and finite, got {v}")))
            }
        }
        fn non_negative(key: &str, v: f64) -> Result<(), (String, String)> {
            if v >= 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err((key.into(), format!("must be >= 0 and finite, got {v}")))
            }
        }
        let r = &self.rmrc;
        non_negative("rmrc.beta", r.beta)?;
        non_negative("rmrc.alpha", r.alpha)?;
        for (name, w) in &r.weights {
            positive(&format!("rmrc.weights.{name}"), *w)?;
        }
        non_negative("rmrc.damping_threshold", r.damping_threshold)?;
        non_negative("rmrc.damping_max", r.damping_max)?;
        if r.damping_threshold > 0.0 && r.damping_max == 0.0 {
            return Err((
                "rmrc.damping_max".into(),
                "must be > 0 when damping_threshold > 0".into(),
            ));
        }
        let c = &self.contact;
        positive("contact.stiffness", c.stiffness)?;
        positive("contact.time_constant", c.time_constant)?;
        non_negative("contact.damping", c.damping)?;
        non_negative("contact.epsilon_e", c.epsilon_e)?;
        non_negative("contact.k_min", c.k_min)?;
        let t = &self.transition;
        positive("transition.d_t", t.d_t)?;
        positive("transition.t_t_max", t.t_t_max)?;
        positive("transition.t_t_min", t.t_t_min)?;
        positive("transition.t_t_fixed", t.t_t_fixed)?;
        if t.t_t_min > t.t_t_max {
            return Err((
                "transition.t_t_min".into(),
                format!("must be <= t_t_max ({})", t.t_t_max),
            ));
        }
        positive("limiter.prismatic", self.limiter.prismatic)?;
        positive("limiter.revolute", self.limiter.revolute)?;
        let m = &self.combined;
        if self.controller == ControllerKind::Combined && self.rmrc.beta <= 0.0 {
            return Err((
                "rmrc.beta".into(),
                "must be > 0 with controller = \"combined\" (the drift compensation bounds the path deviation and brings the end effector back)".into(),
            ));
        }
        non_negative("combined.force_limit", m.force_limit)?;
        positive("combined.time_constant", m.time_constant)?;
        non_negative("combined.onset_force", m.onset_force)?;
        non_negative("combined.max_deviation", m.max_deviation)?;
        let e = &self.stiffness;
        if !(e.forgetting > 0.0 && e.forgetting <= 1.0) {
            return Err((
                "stiffness.forgetting".into(),
                format!("must be in (0, 1], got {}", e.forgetting),
            ));
        }
        non_negative("stiffness.min_force", e.min_force)?;
        non_negative("stiffness.min_excitation", e.min_excitation)?;
        positive("stiffness.max_relative_std", e.max_relative_std)?;
        positive("stiffness.c_min", e.c_min)?;
        positive("stiffness.c_max", e.c_max)?;
        if e.c_min > e.c_max {
            return Err((
                "stiffness.c_min".into(),
                format!("must be <= c_max ({})", e.c_max),
            ));
        }
        non_negative("stiffness.reset_gap_s", e.reset_gap_s)?;
        non_negative("stiffness.min_speed", e.min_speed)?;
        non_negative("stiffness.settle_s", e.settle_s)?;
        if let Err(err) = e.filter_spec().validate() {
            return Err((
                format!("stiffness.filter_{}", err.parameter())
                    .replace("filter_sample_rate_hz", "filter"),
                err.to_string(),
            ));
        }
        let k = &self.costs;
        non_negative("costs.epsilon_lim", k.epsilon_lim)?;
        non_negative("costs.epsilon_coll", k.epsilon_coll)?;
        positive("costs.activation_distance", k.activation_distance)?;
        if k.bodies.len() > crate::costs::MAX_BODIES {
            return Err((
                "costs.bodies".into(),
                format!("at most {} bodies", crate::costs::MAX_BODIES),
            ));
        }
        for (i, b) in k.bodies.iter().enumerate() {
            non_negative(&format!("costs.bodies[{i}].radius"), b.radius)?;
            finite3(&format!("costs.bodies[{i}].a"), &b.a)?;
            if let Some(p) = &b.b {
                finite3(&format!("costs.bodies[{i}].b"), p)?;
            }
        }
        let s = &self.scene;
        if s.spheres.len() + s.capsules.len() > crate::costs::MAX_BODIES {
            return Err((
                "scene".into(),
                format!("at most {} obstacles in all", crate::costs::MAX_BODIES),
            ));
        }
        for (i, o) in s.spheres.iter().enumerate() {
            non_negative(&format!("scene.spheres[{i}].radius"), o.radius)?;
            finite3(&format!("scene.spheres[{i}].center"), &o.center)?;
        }
        for (i, o) in s.capsules.iter().enumerate() {
            non_negative(&format!("scene.capsules[{i}].radius"), o.radius)?;
            finite3(&format!("scene.capsules[{i}].a"), &o.a)?;
            finite3(&format!("scene.capsules[{i}].b"), &o.b)?;
        }
        let g = &self.goal;
        non_negative("goal.clearance", g.clearance)?;
        if let Some(p) = &g.workspace_min {
            finite3("goal.workspace_min", p)?;
        }
        if let Some(p) = &g.workspace_max {
            finite3("goal.workspace_max", p)?;
        }
        if let (Some(lo), Some(hi)) = (&g.workspace_min, &g.workspace_max)
            && (0..3).any(|i| lo[i] >= hi[i])
        {
            return Err((
                "goal.workspace_max".into(),
                format!("must be above workspace_min {lo:?} on every axis, got {hi:?}"),
            ));
        }
        let tr = &self.trajectory;
        positive("trajectory.max_speed", tr.max_speed)?;
        positive("trajectory.max_accel", tr.max_accel)?;
        if tr.waypoints.len() > crate::trajectory::MAX_SEGMENTS {
            return Err((
                "trajectory.waypoints".into(),
                format!("at most {} waypoints", crate::trajectory::MAX_SEGMENTS),
            ));
        }
        for (i, w) in tr.waypoints.iter().enumerate() {
            finite3(&format!("trajectory.waypoints[{i}]"), w)?;
        }
        if !tr.durations.is_empty() && tr.durations.len() != tr.waypoints.len() {
            return Err((
                "trajectory.durations".into(),
                format!(
                    "{} durations for {} waypoints",
                    tr.durations.len(),
                    tr.waypoints.len()
                ),
            ));
        }
        for (i, d) in tr.durations.iter().enumerate() {
            positive(&format!("trajectory.durations[{i}]"), *d)?;
        }
        if self.contacts.len() > crate::MAX_CONTACTS {
            return Err((
                "contacts".into(),
                format!("at most {} contact slots", crate::MAX_CONTACTS),
            ));
        }
        for (i, c) in self.contacts.iter().enumerate() {
            finite3(&format!("contacts[{i}].point"), &c.point)?;
        }
        positive("safety.max_dt", self.safety.max_dt)?;
        Ok(())
    }

    /// The damping settings of eq. (8).
    pub fn damping(&self) -> Damping {
        Damping {
            threshold: self.rmrc.damping_threshold,
            lambda_max: self.rmrc.damping_max,
        }
    }

    /// The contact controller settings (eqs. (30)-(34), IV-E).
    pub fn controller_settings(&self) -> ControllerSettings {
        let c = &self.contact;
        let t = &self.transition;
        ControllerSettings {
            dynamics: SecondOrder {
                c: c.stiffness,
                t: c.time_constant,
                d: c.damping,
            },
            feedforward: match c.feedforward {
                FeedforwardMode::Off => Feedforward::Off,
                FeedforwardMode::ContactOnly => Feedforward::ContactOnly,
                FeedforwardMode::Continuous => Feedforward::Continuous,
            },
            transition: match t.mode {
                TransitionMode::Hold => Transition::Hold,
                TransitionMode::Fixed => Transition::Fixed { t_t: t.t_t_fixed },
                TransitionMode::Distance => Transition::Distance {
                    d_t: t.d_t,
                    t_max: t.t_t_max,
                    t_min: t.t_t_min,
                },
            },
        }
    }
}

fn finite3(key: &str, v: &[f64; 3]) -> Result<(), (String, String)> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err((key.into(), format!("must be finite, got {v:?}")))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn default_toml() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/planner/default.toml")
    }

    #[test]
    fn default_file_equals_built_in_defaults() {
        let cfg = PlannerConfig::load(&default_toml()).expect("default.toml loads");
        assert_eq!(cfg, PlannerConfig::default());
    }

    #[test]
    fn paper_values_are_the_defaults() {
        let c = PlannerConfig::default();
        assert_eq!(c.contact.stiffness, 60.0);
        assert_eq!(c.contact.time_constant, 0.1837);
        assert_eq!(c.contact.damping, 0.1633);
        assert_eq!(c.contact.epsilon_e, 1.0);
        assert_eq!((c.limiter.prismatic, c.limiter.revolute), (2.0, 2.0));
        assert_eq!((c.transition.t_t_max, c.transition.d_t), (1.0, 0.05));
        assert_eq!(c.transition.mode, TransitionMode::Distance);
        assert!(c.validate().is_ok());
    }

    #[test]
    fn errors_name_file_key_and_reason() {
        let e = PlannerConfig::from_toml_str("[contact]\nstiffness = 0.0\n", "p.toml").unwrap_err();
        assert_eq!(
            e.to_string(),
            "p.toml: contact.stiffness: must be positive and finite, got 0"
        );
        let e = PlannerConfig::from_toml_str("[contact]\ndamping = -0.1\n", "p.toml").unwrap_err();
        assert!(e.to_string().contains("contact.damping"), "{e}");
        let e = PlannerConfig::from_toml_str("[contact]\nstifness = 1.0\n", "p.toml").unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.starts_with("p.toml:") && msg.contains("stifness"),
            "{msg}"
        );
        let e = PlannerConfig::from_toml_str("controller = \"fancy\"\n", "p.toml").unwrap_err();
        assert!(e.to_string().contains("fancy"), "{e}");
        let e =
            PlannerConfig::from_toml_str("[rmrc.weights]\njoint1 = -2.0\n", "p.toml").unwrap_err();
        assert!(e.to_string().contains("rmrc.weights.joint1"), "{e}");
        let e = PlannerConfig::from_toml_str(
            "[trajectory]\nwaypoints = [[0.0, 0.0, 0.0]]\ndurations = [1.0, 2.0]\n",
            "p.toml",
        )
        .unwrap_err();
        assert!(e.to_string().contains("trajectory.durations"), "{e}");
        let e = PlannerConfig::from_toml_str("[contact]\nforce_threshold = 2.0\n", "p.toml")
            .unwrap_err();
        assert!(
            e.to_string()
                .starts_with("p.toml: contact.force_threshold: removed: F_th of eq. (35) is")
                && e.to_string().contains("[filter] threshold_n"),
            "{e}"
        );
        let e = PlannerConfig::load(Path::new("/nonexistent/planner.toml")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/planner.toml"), "{e}");
    }

    #[test]
    fn every_controller_kind_parses() {
        for k in [
            "baseline",
            "gradient",
            "nullspace",
            "taskspace",
            "jointspace",
            "combined",
        ] {
            let cfg =
                PlannerConfig::from_toml_str(&format!("controller = \"{k}\"\n"), "x").expect(k);
            assert_eq!(cfg.controller.name(), k);
        }
    }
}
