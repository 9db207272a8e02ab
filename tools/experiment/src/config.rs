//! The experiment file (`config/experiments/elastic_band.toml`) and the goal file it names.
//!
//! Paths inside both are relative to the working directory (the repository root), like every
//! path in touchplan's launch and stage configurations.

use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Errors reading an experiment's configuration: always name the file, and the key where one
/// is at fault.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not valid TOML or does not match the expected keys (the message names the
    /// key and line).
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// toml's message (key, line, reason).
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{path}: key `{key}`: {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The key at fault.
        key: String,
        /// Why.
        reason: String,
    },
}

fn invalid(path: &Path, key: impl Into<String>, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        path: path.to_path_buf(),
        key: key.into(),
        reason: reason.into(),
    }
}

fn read(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.to_path_buf(),
        source,
    })
}

fn parse<T: for<'de> Deserialize<'de>>(path: &Path, text: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        path: path.to_path_buf(),
        message: e.to_string().trim_end().to_string(),
    })
}

fn default_launch() -> PathBuf {
    PathBuf::from("config/launch/sim.toml")
}

fn default_startup_timeout() -> f64 {
    90.0
}

fn default_threshold() -> f64 {
    2.0
}

/// One controller of the comparison.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// Its name in the report (`baseline`, `gradient`, `feedback`); also the name of its
    /// directory and recording.
    pub name: String,
    /// The planner configuration that selects it.
    pub planner_config: PathBuf,
    /// Take the band out of the scene this long after the goal (`SimControl::OBSTACLE` off,
    /// every band): the contact is gone, e.g. to see the combined controller return to its line.
    #[serde(default)]
    pub obstacle_off_after_s: Option<f64>,
}

/// The experiment file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// The launch file whose planner and sim stages are pointed at the experiment's configs.
    #[serde(default = "default_launch")]
    pub launch_template: PathBuf,
    /// The sim configuration of the scene (start configuration, band).
    pub sim_config: PathBuf,
    /// The goal file: `waypoints`, `durations`, `start_after_s`.
    pub goal: PathBuf,
    /// Recording time after the goal is published (s).
    pub duration_s: f64,
    /// Time allowed from `touchplan up` to the supervisor reporting Running (s).
    #[serde(default = "default_startup_timeout")]
    pub startup_timeout_s: f64,
    /// The report's contact threshold (N).
    #[serde(default = "default_threshold")]
    pub threshold_n: f64,
    /// The controllers, in the report's order.
    pub controllers: Vec<ControllerSpec>,
    /// Beyond the paper: the two-contact scene ([`crate::two_contacts`]).
    #[serde(default)]
    pub two_contacts: Option<crate::two_contacts::TwoContactsConfig>,
}

impl ExperimentConfig {
    /// Reads and checks an experiment file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let c: Self = parse(path, &read(path)?)?;
        c.validate(path)?;
        Ok(c)
    }

    /// Checks ranges and names (`path` is used in the errors).
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return Err(invalid(path, "duration_s", "must be a finite time > 0 s"));
        }
        if !(self.startup_timeout_s.is_finite() && self.startup_timeout_s > 0.0) {
            return Err(invalid(
                path,
                "startup_timeout_s",
                "must be a finite time > 0 s",
            ));
        }
        if !(self.threshold_n.is_finite() && self.threshold_n >= 0.0) {
            return Err(invalid(
                path,
                "threshold_n",
                "must be a finite force >= 0 N",
            ));
        }
        if self.controllers.is_empty() {
            return Err(invalid(path, "controllers", "at least one controller"));
        }
        let mut seen = std::collections::HashSet::new();
        for (i, c) in self.controllers.iter().enumerate() {
            let key = format!("controllers[{i}].name");
            let ok = !c.name.is_empty()
                && c.name.len() <= 24
                && c.name
                    .chars()
                    .all(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == '-');
            if !ok {
                return Err(invalid(
                    path,
                    key,
                    format!("{:?}: use 1-24 letters, digits, '-' or '_'", c.name),
                ));
            }
            if !seen.insert(c.name.as_str()) {
                return Err(invalid(path, key, format!("{:?} appears twice", c.name)));
            }
            if let Some(t) = c.obstacle_off_after_s
                && !(t.is_finite() && t >= 0.0)
            {
                return Err(invalid(
                    path,
                    format!("controllers[{i}].obstacle_off_after_s"),
                    "must be a time >= 0 s",
                ));
            }
        }
        if let Some(t) = &self.two_contacts {
            if !(t.duration_s.is_finite() && t.duration_s > 0.0) {
                return Err(invalid(
                    path,
                    "two_contacts.duration_s",
                    "must be a finite time > 0 s",
                ));
            }
            if t.controllers.is_empty() {
                return Err(invalid(
                    path,
                    "two_contacts.controllers",
                    "at least one controller",
                ));
            }
        }
        Ok(())
    }

    /// The controllers named in `names` (all if empty), in the order of `names`.
    pub fn select(&self, names: &[String]) -> Result<Vec<ControllerSpec>, String> {
        if names.is_empty() {
            return Ok(self.controllers.clone());
        }
        names
            .iter()
            .map(|n| {
                self.controllers
                    .iter()
                    .find(|c| &c.name == n)
                    .cloned()
                    .ok_or_else(|| {
                        let known: Vec<&str> =
                            self.controllers.iter().map(|c| c.name.as_str()).collect();
                        format!(
                            "unknown controller {n:?}; the experiment has {}",
                            known.join(", ")
                        )
                    })
            })
            .collect()
    }
}

/// The goal file: the straight task-space line of the experiment.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalFile {
    /// End-effector way-points, world frame (m).
    pub waypoints: Vec<[f64; 3]>,
    /// Duration of each segment (s); empty = from the planner's speed limits.
    #[serde(default)]
    pub durations: Vec<f64>,
    /// Time from the supervisor reporting Running to publishing the goal (s).
    #[serde(default)]
    pub start_after_s: f64,
}

impl GoalFile {
    /// Reads and checks a goal file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let g: Self = parse(path, &read(path)?)?;
        g.validate(path)?;
        Ok(g)
    }

    /// Checks the goal against the contract's capacity (`path` is used in the errors).
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let max = touchplan_ipc::MAX_WAYPOINTS;
        if self.waypoints.is_empty() || self.waypoints.len() > max {
            return Err(invalid(path, "waypoints", format!("1 to {max} way-points")));
        }
        for (i, w) in self.waypoints.iter().enumerate() {
            if !w.iter().all(|x| x.is_finite()) {
                return Err(invalid(path, format!("waypoints[{i}]"), "not finite"));
            }
        }
        if !self.durations.is_empty() && self.durations.len() != self.waypoints.len() {
            return Err(invalid(
                path,
                "durations",
                format!(
                    "{} durations for {} way-points: one per way-point, or none",
                    self.durations.len(),
                    self.waypoints.len()
                ),
            ));
        }
        for (i, d) in self.durations.iter().enumerate() {
            if !(d.is_finite() && *d > 0.0) {
                return Err(invalid(
                    path,
                    format!("durations[{i}]"),
                    "must be a time > 0 s",
                ));
            }
        }
        if !(self.start_after_s.is_finite() && self.start_after_s >= 0.0) {
            return Err(invalid(path, "start_after_s", "must be a time >= 0 s"));
        }
        Ok(())
    }

    /// The goal as the planner receives it.
    pub fn task_goal(&self, goal_id: u64) -> touchplan_ipc::TaskGoal {
        let mut g = touchplan_ipc::TaskGoal {
            goal_id,
            count: self.waypoints.len() as u32,
            ..Default::default()
        };
        for (dst, src) in g.waypoints.iter_mut().zip(&self.waypoints) {
            *dst = *src;
        }
        for (dst, src) in g.durations.iter_mut().zip(&self.durations) {
            *dst = *src;
        }
        g
    }

    /// Sum of the segment durations (s; 0 if none are given).
    pub fn total_duration(&self) -> f64 {
        self.durations.iter().sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn exp(text: &str) -> Result<ExperimentConfig, ConfigError> {
        let c: ExperimentConfig = parse(Path::new("x.toml"), text)?;
        c.validate(Path::new("x.toml"))?;
        Ok(c)
    }

    const OK: &str = r#"
sim_config = "s.toml"
goal = "g.toml"
duration_s = 8.0
[[controllers]]
name = "baseline"
planner_config = "b.toml"
[[controllers]]
name = "feedback"
planner_config = "f.toml"
"#;

    #[test]
    fn a_valid_file_with_defaults() {
        let c = exp(OK).expect("valid");
        assert_eq!(c.launch_template, PathBuf::from("config/launch/sim.toml"));
        assert_eq!(c.threshold_n, 2.0);
        assert_eq!(c.controllers.len(), 2);
        let sel = c.select(&["feedback".into()]).expect("known");
        assert_eq!(sel[0].planner_config, PathBuf::from("f.toml"));
        assert!(
            c.select(&["nope".into()])
                .expect_err("an error")
                .contains("baseline")
        );
    }

    #[test]
    fn the_committed_experiment_file_loads() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let c = ExperimentConfig::load(&root.join("config/experiments/elastic_band.toml"))
            .expect("config/experiments/elastic_band.toml");
        let names: Vec<&str> = c.controllers.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["baseline", "gradient", "feedback", "combined"]);
        assert!(c.controllers[3].obstacle_off_after_s.is_some());
        let two = c.two_contacts.expect("the two-contact scene");
        assert_eq!(two.controllers.len(), 3);
    }

    #[test]
    fn errors_name_file_and_key() {
        let e = exp(&OK.replace("duration_s = 8.0", "duration_s = -1.0")).expect_err("an error");
        let s = e.to_string();
        assert!(s.contains("x.toml") && s.contains("duration_s"), "{s}");
        let e = exp(&format!("{OK}\nbogus = 1\n"))
            .expect_err("an error")
            .to_string();
        assert!(e.contains("x.toml") && e.contains("bogus"), "{e}");
        let e = exp(&OK.replace("\"feedback\"", "\"baseline\""))
            .expect_err("an error")
            .to_string();
        assert!(
            e.contains("controllers[1].name") && e.contains("twice"),
            "{e}"
        );
        let e = exp(&OK.replace("\"feedback\"", "\"a b\""))
            .expect_err("an error")
            .to_string();
        assert!(e.contains("controllers[1].name"), "{e}");
        let e = exp(&OK.replace("goal = \"g.toml\"\n", ""))
            .expect_err("an error")
            .to_string();
        assert!(e.contains("goal"), "{e}");
    }

    #[test]
    fn goal_files() {
        let p = Path::new("g.toml");
        let g: GoalFile = parse(
            p,
            "waypoints = [[1.0, 0.0, 1.0], [1.2, 0.1, 1.0]]\ndurations = [2.0, 3.0]\nstart_after_s = 0.5\n",
        )
        .expect("parse");
        g.validate(p).expect("valid");
        let tg = g.task_goal(7);
        assert_eq!(tg.count, 2);
        assert_eq!(tg.waypoints[1], [1.2, 0.1, 1.0]);
        assert_eq!(tg.durations[..2], [2.0, 3.0]);
        assert_eq!(g.total_duration(), 5.0);
        let bad: GoalFile =
            parse(p, "waypoints = [[1.0, 0.0, 1.0]]\ndurations = [1.0, 2.0]\n").expect("parse");
        let e = bad.validate(p).expect_err("an error").to_string();
        assert!(e.contains("g.toml") && e.contains("durations"), "{e}");
        let e = parse::<GoalFile>(p, "waypoints = []\nspeed = 1\n")
            .expect_err("an error")
            .to_string();
        assert!(e.contains("speed"), "{e}");
        let none: GoalFile = parse(p, "waypoints = []\n").expect("parse");
        assert!(
            none.validate(p)
                .expect_err("an error")
                .to_string()
                .contains("waypoints")
        );
    }
}
