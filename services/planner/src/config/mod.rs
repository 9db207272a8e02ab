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

mod control;
mod motion;
mod scene;
mod validate;

pub use control::*;
pub use motion::*;
pub use scene::*;

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::feedback::{ControllerSettings, Feedforward, SecondOrder, Transition};
use crate::rmrc::Damping;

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
