//! # touchplan-experiment: the paper's experiments end to end
//!
//! `elastic-band` (Schuetz et al., Sec. V): the arm follows a straight task-space line and
//! hits a vertical elastic band with link 4, once per controller (baseline RMRC eq. (8), the
//! gradient approach eq. (14), the nullspace feedback controller eq. (31)). For each
//! controller this crate
//!
//! 1. writes `DIR/<controller>/launch.toml` from the experiment's launch template, with the
//!    planner stage's `--config` set to the controller's planner configuration and the sim
//!    stage's to the experiment's sim configuration ([`launch`]);
//! 2. starts `touchplan up` on it in a private iceoryx2 domain (own namespace, root, prefix;
//!    removed afterwards) and the recorder (`touchplan-record`, in a thread of this process);
//! 3. waits for the supervisor's heartbeat to say Running, publishes the goal after
//!    `start_after_s`, prints one progress line per second, and after `duration_s` stops the
//!    recording (`DIR/<controller>.mcap`) and then the pipeline;
//!
//! and finally writes the report over all recordings (`fig6`, `fig7` as PNG and SVG,
//! `report.md`) with `touchplan-report`.
//!
//! With `--clock lockstep` ([`clock`]) the stages' own cycle steps run in this process on one
//! virtual clock instead ([`lockstep`]), each run recorded to `DIR/<controller>.mcap` with the
//! recorder's file writer ([`recording`]; `touchplan replay` feeds such a recording to a stage).
//!
//! The experiment file is `config/experiments/elastic_band.toml` ([`config`]).

pub mod clock;
pub mod config;
pub mod findings;
pub mod launch;
pub mod lockstep;
pub mod recording;
mod run;
pub mod stiffness;
pub mod two_contacts;
pub mod validity;

pub use config::{ConfigError, ControllerSpec, ExperimentConfig, GoalFile};
pub use run::{ExperimentError, Options, Outcome, RunResult, resolve_touchplan, run};
