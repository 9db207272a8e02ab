//! # touchplan-replay: a recording's inputs of one stage fed to that stage, or to the
//! executable that replaces it, in lockstep; its outputs recorded and compared field by field
//!
//! `touchplan replay REC.mcap --stage planner [--command EXE [-- ARGS]] [--out OUT.mcap]`
//! ([`replay`]): the recorded inputs of the stage (for the planner: joint states, contact
//! forces, goals: [`planner`]) go, cycle by cycle in recorded order, to the shipped stage's
//! library step (built from the configuration the recording names: metadata of a lockstep
//! recording, `touchplan experiment --clock lockstep`) or to `EXE`, started in a sandbox of its
//! own and fed across processes, one cycle after the other ([`process`]). Its outputs go to a
//! new recording (default `<rec>.replay-<stage>.mcap`, the recorder's channels) and are
//! compared with the recorded ones per field: max absolute difference, first differing cycle
//! ([`compare`]). The shipped planner replayed on its own lockstep recording reproduces its
//! outputs exactly.

pub mod compare;
pub mod planner;
pub mod process;
pub mod recording;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use touchplan_ipc::Namespace;
use touchplan_ipc::registry::{self, TopicInfo};
use touchplan_record::context::ContextBuilder;
use touchplan_record::file::SampleFile;

/// Errors of a replay.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The recording could not be read.
    #[error("{path}: {reason}")]
    Recording {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The recording lacks an input of the stage.
    #[error(
        "{path}: no {topic} messages: the recording lacks an input of the {stage} stage (it needs joint states and contact forces)"
    )]
    MissingInput {
        /// The file.
        path: PathBuf,
        /// The missing topic.
        topic: &'static str,
        /// The stage.
        stage: &'static str,
    },
    /// The stage's configuration did not load.
    #[error("configuration: {0}")]
    Config(String),
    /// The replaced stage's process failed.
    #[error("stage: {0}")]
    Stage(String),
    /// The stage gave no output for a cycle in time.
    #[error("the stage gave no output for cycle {cycle} (no {topic} within {:.1} s)", waited.as_secs_f64())]
    NoOutput {
        /// The cycle.
        cycle: u64,
        /// The output topic waited for.
        topic: &'static str,
        /// How long.
        waited: Duration,
    },
    /// Writing the replay's recording failed.
    #[error(transparent)]
    Write(#[from] touchplan_record::RecordError),
}

/// The stages a replay can feed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StageKind {
    /// The planner: joint states, contact forces, goals in; joint commands, planner status out.
    Planner,
}

impl StageKind {
    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Planner => "planner",
        }
    }
}

/// What to replay.
#[derive(Debug, Clone)]
pub struct Options {
    /// The recording.
    pub recording: PathBuf,
    /// The stage.
    pub stage: StageKind,
    /// The executable that replaces it (None: the shipped stage's library step).
    pub command: Option<PathBuf>,
    /// Its arguments.
    pub args: Vec<String>,
    /// Its working directory (None: the replay's).
    pub workdir: Option<PathBuf>,
    /// The replay's recording (None: `<rec>.replay-<stage>.mcap`).
    pub out: Option<PathBuf>,
    /// The planner configuration (None: the recording's, else the planner's default).
    pub planner_config: Option<PathBuf>,
    /// The robot model (None: the recording's, else the planner's default).
    pub urdf: Option<PathBuf>,
    /// The chain's base link (None: the recording's, else `base_link`).
    pub base: Option<String>,
    /// The chain's tip link (None: the recording's, else `tool0`).
    pub tip: Option<String>,
    /// Waits of the cross-process replay.
    pub waits: planner::Waits,
}

impl Options {
    /// Replays `recording` into `stage` in this process, defaults otherwise.
    pub fn new(recording: impl Into<PathBuf>, stage: StageKind) -> Self {
        Self {
            recording: recording.into(),
            stage,
            command: None,
            args: Vec::new(),
            workdir: None,
            out: None,
            planner_config: None,
            urdf: None,
            base: None,
            tip: None,
            waits: planner::Waits {
                ready: Duration::from_secs(20),
                output: Duration::from_secs(2),
                goal_ack: Duration::from_secs(2),
            },
        }
    }

    /// The replay's recording.
    pub fn out_path(&self) -> PathBuf {
        self.out.clone().unwrap_or_else(|| {
            let stem = self
                .recording
                .file_stem()
                .map_or_else(|| "recording".into(), |s| s.to_string_lossy().into_owned());
            self.recording
                .with_file_name(format!("{stem}.replay-{}.mcap", self.stage.name()))
        })
    }
}

/// What a replay did.
#[derive(Debug)]
pub struct Outcome {
    /// The replay's recording.
    pub out: PathBuf,
    /// Who was fed: the shipped stage (its configuration) or the executable.
    pub replaced_by: String,
    /// Cycles fed.
    pub cycles: usize,
    /// Wall time.
    pub wall: Duration,
    /// The comparison with the recorded outputs.
    pub comparison: compare::Comparison,
    /// Things worth saying that are not faults.
    pub notes: Vec<String>,
    /// The sandbox a replacing executable ran in (removed when the replay returns).
    pub sandbox: Option<touchplan_ipc::IoxSettings>,
}

fn json_by_cycle<T: touchplan_ipc::Contract + touchplan_ipc::HasHeader>(
    topic: &'static TopicInfo,
    v: &[T],
) -> Vec<(u64, serde_json::Value)> {
    v.iter()
        .filter_map(|x| {
            let s = registry::RawSample::new(topic, x)?;
            Some((x.header().cycle, s.to_json()))
        })
        .collect()
}

/// Runs the replay of `opts` (see the crate documentation).
pub fn replay(opts: &Options) -> Result<Outcome, ReplayError> {
    let t0 = Instant::now();
    let feed = planner::feed(&opts.recording)?;
    let out = opts.out_path();
    let ns = Namespace::new("replay").map_err(|e| ReplayError::Config(e.to_string()))?;
    let mut ctx = ContextBuilder {
        no_urdf: true,
        ..Default::default()
    }
    .build(ns.as_str())
    .map_err(|e| ReplayError::Config(e.to_string()))?;
    // the recording's description of the run, and what this replay was
    for (k, v) in &feed.recording.metadata {
        if !["commit", "recorder", "namespace"].contains(&k.as_str()) {
            ctx.metadata.insert(k.clone(), v.clone());
        }
    }
    ctx.metadata
        .insert("replay_of".into(), opts.recording.display().to_string());
    ctx.metadata
        .insert("replay_stage".into(), opts.stage.name().into());
    let topics = [
        planner_info(&touchplan_ipc::topics::JOINT_STATE),
        planner_info(&touchplan_ipc::topics::CONTACT_FORCE),
        planner_info(&touchplan_ipc::topics::TASK_GOAL),
        planner_info(&touchplan_ipc::topics::JOINT_COMMAND),
        planner_info(&touchplan_ipc::topics::PLANNER_STATUS),
        planner_info(&touchplan_ipc::topics::ACTIVE_GOAL),
    ];
    let mut notes = Vec::new();
    let mut sandbox = None;
    let (replaced_by, sink) = match &opts.command {
        None => {
            let (mut stage, what) = planner::shipped_stage(opts, &feed.recording)?;
            ctx.metadata
                .insert("replay_command".into(), format!("library: {what}"));
            let file = SampleFile::create(&out, &ns, &topics, &ctx, true, 10, 0)?;
            let mut sink = planner::Sink::new(file);
            planner::run_library(&feed, &mut stage, &mut sink)?;
            (
                format!("the shipped planner stage (library step), {what}"),
                sink,
            )
        }
        Some(exe) => {
            let what = std::iter::once(exe.display().to_string())
                .chain(opts.args.iter().cloned())
                .collect::<Vec<_>>()
                .join(" ");
            ctx.metadata.insert("replay_command".into(), what.clone());
            let file = SampleFile::create(&out, &ns, &topics, &ctx, true, 10, 0)?;
            let mut sink = planner::Sink::new(file);
            let n = planner::run_process(
                &feed,
                exe,
                &opts.args,
                opts.workdir.as_deref(),
                opts.waits,
                &mut sink,
            )?;
            sandbox = n.sandbox;
            for g in n.unacknowledged_goals {
                notes.push(format!(
                    "goal {g}: the stage did not acknowledge it on planner/active_goal within {:.1} s \
                     (the next cycle went out anyway)",
                    opts.waits.goal_ack.as_secs_f64()
                ));
            }
            (what, sink)
        }
    };
    let (commands, status) = sink.finish()?;
    if !feed.recording.lockstep() {
        notes.push(
            "the recording was not made in lockstep: its inputs are what the real-time run's \
             recorder received, so differences are expected"
                .into(),
        );
    }
    let cmd_t = planner_info(&touchplan_ipc::topics::JOINT_COMMAND);
    let st_t = planner_info(&touchplan_ipc::topics::PLANNER_STATUS);
    let comparison = compare::Comparison {
        topics: vec![
            compare::compare(
                cmd_t.suffix,
                &json_by_cycle(cmd_t, &feed.commands),
                &json_by_cycle(cmd_t, &commands),
            ),
            compare::compare(
                st_t.suffix,
                &json_by_cycle(st_t, &feed.status),
                &json_by_cycle(st_t, &status),
            ),
        ],
    };
    Ok(Outcome {
        out,
        replaced_by,
        cycles: feed.cycles.len(),
        wall: t0.elapsed(),
        comparison,
        notes,
        sandbox,
    })
}

fn planner_info<T: touchplan_ipc::Contract>(t: &touchplan_ipc::Topic<T>) -> &'static TopicInfo {
    registry::info(t).unwrap_or_else(|| unreachable!("every topic is registered"))
}

/// `rec.mcap` -> `rec.replay-planner.mcap` (see [`Options::out_path`]).
pub fn default_out(recording: &Path, stage: StageKind) -> PathBuf {
    Options::new(recording, stage).out_path()
}
