//! The lockstep run's recording: `DIR/<controller>.mcap`, written by the recorder's own file
//! writer ([`touchplan_record::file::SampleFile`]: the same channels, schemas and JSON messages
//! as a real-time recording), every message at its virtual time (`log_time` = `publish_time` =
//! the header's `t_produced_ns`, the virtual clock of its cycle, ns from the run's start).
//!
//! The `touchplan` metadata record says how to replay it (`touchplan replay REC.mcap --stage
//! planner` needs no flags): `clock` = `lockstep`, the controller, the planner configuration
//! and robot model the planner stage was built from (`planner_config`, `planner_urdf`,
//! `planner_base`, `planner_tip`: paths as attached) and `period_ns`. The planner, sim and goal
//! files are attached (the URDF as well, by the recorder's context).
//!
//! Two lockstep runs of the same scene give the same messages, byte for byte (the file's
//! metadata differs only in `commit`).

use crate::lockstep::{LockstepError, Scene, Trace};
use std::path::{Path, PathBuf};
use touchplan_ipc::Namespace;
use touchplan_ipc::registry::{RawSample, TOPICS};
use touchplan_record::RecordError;
use touchplan_record::context::ContextBuilder;
use touchplan_record::file::SampleFile;

/// Metadata value of `clock` in a lockstep recording.
pub const LOCKSTEP: &str = "lockstep";

/// The namespace a lockstep recording names (its channels' `service`).
pub const NAMESPACE: &str = "lockstep";

/// The files a lockstep run was built from, absolute.
#[derive(Debug, Clone)]
pub struct SceneFiles {
    /// The directory the scene's relative paths start from (the repository root).
    pub root: PathBuf,
    /// The controller's name.
    pub controller: String,
    /// The planner configuration.
    pub planner_config: PathBuf,
    /// The sim configuration.
    pub sim_config: PathBuf,
    /// The goal file.
    pub goal: PathBuf,
}

/// Errors writing a lockstep recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The file could not be written.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// The recording's context (URDF, attachments) could not be read.
    #[error("{path}: {reason}")]
    Context {
        /// The recording.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The run failed.
    #[error(transparent)]
    Run(#[from] LockstepError),
}

/// Runs `scene` in lockstep ([`crate::lockstep::run_tapped`]) and records every message to
/// `out`.
pub fn run_recorded(
    scene: &Scene,
    files: &SceneFiles,
    out: &Path,
) -> Result<Trace, RecordingError> {
    let ns = Namespace::new(NAMESPACE).map_err(|e| RecordingError::Context {
        path: out.to_path_buf(),
        reason: e.to_string(),
    })?;
    let urdf = files.root.join(&scene.sim.file.robot);
    let ctx_err = |e: &dyn std::fmt::Display| RecordingError::Context {
        path: out.to_path_buf(),
        reason: e.to_string(),
    };
    let mut ctx = ContextBuilder {
        urdf: Some(urdf.clone()),
        extra: vec![
            files.planner_config.clone(),
            files.sim_config.clone(),
            files.goal.clone(),
        ],
        ..Default::default()
    }
    .build(ns.as_str())
    .map_err(|e| ctx_err(&e))?;
    let meta = [
        ("clock", LOCKSTEP.to_string()),
        ("controller", files.controller.clone()),
        ("planner_config", files.planner_config.display().to_string()),
        ("planner_urdf", urdf.display().to_string()),
        ("planner_base", scene.sim.file.base_link.clone()),
        ("planner_tip", scene.sim.file.tip_link.clone()),
        ("sim_config", files.sim_config.display().to_string()),
        ("goal", files.goal.display().to_string()),
        ("period_ns", "1000000".to_string()),
        ("clock_offset_ns", "0".to_string()),
        ("start_time_ns", "0".to_string()),
        (
            "log_time",
            "virtual time (ns since the lockstep run's start): log_time = publish_time = the \
             sample's header.t_produced_ns, the virtual time of its cycle"
                .to_string(),
        ),
    ];
    for (k, v) in meta {
        ctx.metadata.insert(k.to_string(), v);
    }
    let topics: Vec<_> = TOPICS.iter().collect();
    let mut file = SampleFile::create(out, &ns, &topics, &ctx, true, 10, 0)?;
    let mut failed: Option<RecordError> = None;
    let trace = crate::lockstep::run_tapped(scene, &mut |s: RawSample| {
        if failed.is_none() {
            let t = s.header().t_produced_ns;
            if let Err(e) = file.write(&s, t, t) {
                failed = Some(e);
            }
        }
    })?;
    if let Some(e) = failed {
        return Err(e.into());
    }
    file.finish()?;
    Ok(trace)
}
