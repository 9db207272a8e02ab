//! The experiment's clock: real time (the stage processes at 1 kHz, the default, and what the
//! robot runs) or lockstep (the stages' own cycle steps one virtual millisecond after the
//! other in this process: [`crate::lockstep`]).
//!
//! Each lockstep run is recorded to `DIR/<controller>.mcap` ([`crate::recording`]: the
//! recorder's channels, every message at its virtual time), which `touchplan replay` feeds to a
//! stage. In lockstep nothing that affects a result reads the wall clock, so a run gives the same
//! numbers on any host, however busy, on one CPU or many: the report's tables are identical
//! from run to run, and so is the digest of every cycle's record ([`Digest`]) that the report
//! ends with. A run goes as fast as the stages compute. What it does not show is the runtime's
//! own timing (deadline misses, lost samples, the failover): use real time for that, and for
//! anything about the robot.

use crate::lockstep::{Scene, Trace};
use crate::run::{ExperimentError, Options};
use crate::{ControllerSpec, ExperimentConfig};
use std::path::Path;
use std::time::Instant;
use touchplan_report::Run;

/// Which clock drives the stages.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Clock {
    /// The stage processes at 1 kHz on the host's clock (the default).
    #[default]
    RealTime,
    /// The stage processes under the supervisor on the lockstep clock
    /// (`touchplan_runtime::lockstep`): the ethercat stage issues tick k+1 when every stage and
    /// this experiment's recorder and goal sender have acknowledged cycle k; every stamp is
    /// the tick's virtual time.
    Lockstep,
    /// The stages' cycle steps in this process, one virtual millisecond after the other (the
    /// fastest; the scenes the binaries cannot run, many short runs).
    InProcess,
}

/// A digest (FNV-1a, 64 bit) of every number of every cycle's record of a run: equal digests,
/// equal runs, bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Digest(pub u64);

impl Digest {
    /// The digest of `trace`.
    pub fn of(trace: &Trace) -> Self {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |v: f64| {
            for b in v.to_bits().to_le_bytes() {
                h ^= u64::from(b);
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
        };
        for s in &trace.samples {
            eat(s.t);
            s.force.iter().for_each(|v| eat(*v));
            s.force_true.iter().for_each(|v| eat(*v));
            eat(s.q_dot_sq);
            eat(s.joint_speed);
            s.w.iter().for_each(|v| eat(*v));
            s.w_d.iter().for_each(|v| eat(*v));
            eat(s.line_deviation);
            s.q.iter().for_each(|v| eat(*v));
            eat(s.status.task_error);
            for c in &s.status.contacts {
                eat(c.force);
                eat(c.k_n);
                eat(c.u_n);
                eat(c.stiffness.unwrap_or(f64::NAN));
            }
        }
        Self(h)
    }
}

impl std::fmt::Display for Digest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:016x}", self.0)
    }
}

/// One controller in lockstep.
#[derive(Debug, Clone)]
pub struct LockstepResult {
    /// The controller.
    pub controller: String,
    /// Simulated seconds after the goal.
    pub simulated_s: f64,
    /// Wall time of the run (s).
    pub wall_s: f64,
    /// Cycles stepped (from the goal on).
    pub cycles: usize,
    /// The digest of every cycle's record.
    pub digest: Digest,
}

/// Runs `controllers` in lockstep: per controller the scene of the experiment file (its sim
/// configuration and goal, the controller's planner configuration), `duration` simulated
/// seconds after the goal. Returns the runs as the report reads them and the per-run figures.
pub(crate) fn run_lockstep(
    opts: &Options,
    cfg: &ExperimentConfig,
    controllers: &[ControllerSpec],
    duration: f64,
) -> Result<LockstepRuns, ExperimentError> {
    let wd: &Path = &opts.workdir;
    let mut runs = Vec::new();
    let mut traces = Vec::new();
    let mut results = Vec::new();
    for c in controllers {
        if opts.cancel.load(std::sync::atomic::Ordering::Relaxed) {
            return Err(ExperimentError::Interrupted);
        }
        let mut scene = Scene::load(wd, &cfg.sim_config, &c.planner_config, &cfg.goal, duration)
            .map_err(|e| ExperimentError::Options(format!("{}: {e}", c.name)))?;
        // the controller's scene events, as the real-time and the process runs send them
        if let Some(t) = c.obstacle_off_after_s {
            scene.events.push(crate::lockstep::Event {
                after_goal_s: t,
                control: touchplan_ipc::SimControl {
                    op: touchplan_ipc::SimControl::OBSTACLE,
                    target: u32::MAX,
                    value: [0.0; 6],
                    ..Default::default()
                },
            });
        }
        let files = crate::recording::SceneFiles {
            root: wd.to_path_buf(),
            controller: c.name.clone(),
            planner_config: wd.join(&c.planner_config),
            sim_config: wd.join(&cfg.sim_config),
            goal: wd.join(&cfg.goal),
        };
        let mcap = opts.out.join(format!("{}.mcap", c.name));
        let t0 = Instant::now();
        let trace = crate::recording::run_recorded(&scene, &files, &mcap)
            .map_err(|e| ExperimentError::Options(format!("{}: {e}", c.name)))?;
        let wall_s = t0.elapsed().as_secs_f64();
        let r = LockstepResult {
            controller: c.name.clone(),
            simulated_s: trace.samples.last().map_or(0.0, |s| s.t),
            wall_s,
            cycles: trace.samples.len(),
            digest: Digest::of(&trace),
        };
        if opts.progress {
            eprintln!(
                "{:>9}: {:.1} simulated s in {:.1} s wall ({:.1}x real time), lockstep, digest {}",
                r.controller,
                r.simulated_s,
                r.wall_s,
                r.simulated_s / r.wall_s.max(1e-9),
                r.digest
            );
        }
        runs.push(trace.to_run(&c.name, 0));
        traces.push(trace);
        results.push(r);
    }
    Ok(LockstepRuns {
        runs,
        traces,
        results,
    })
}

/// The runs of [`run_lockstep`].
pub(crate) struct LockstepRuns {
    /// As the report reads them.
    pub runs: Vec<Run>,
    /// Every cycle's record.
    pub traces: Vec<Trace>,
    /// Per run: cycles, times, digest.
    pub results: Vec<LockstepResult>,
}

/// The estimate of contact 0 of a lockstep run, as [`crate::stiffness::read`] reads it from a
/// recording.
pub(crate) fn stiffness_of(trace: &Trace, label: &str) -> crate::stiffness::StiffnessTrace {
    crate::stiffness::StiffnessTrace {
        label: label.to_string(),
        samples: trace
            .samples
            .iter()
            .map(|s| (s.t, s.status.contacts[0].stiffness))
            .collect(),
    }
}

/// The report's lockstep section: the clock, and per run its cycles, wall time and digest.
pub(crate) fn section(results: &[LockstepResult]) -> String {
    let mut s = String::from(
        "## Clock: lockstep\n\nThe stages' own cycle steps, one virtual millisecond after the \
         other in one process (`--clock lockstep`): the numbers do not depend on the host. \
         Equal digests, equal runs, bit for bit.\n\n| controller | simulated s | cycles | digest |\n|---|---|---|---|\n",
    );
    for r in results {
        s.push_str(&format!(
            "| {} | {:.3} | {} | `{}` |\n",
            r.controller, r.simulated_s, r.cycles, r.digest
        ));
    }
    s
}

/// The report's section for a lockstep run of the stage processes: per run its simulated time
/// and cycles (the wall time is the host's and stays out of the report, which is the same on
/// any host; the command's output says it).
pub(crate) fn section_processes(results: &[crate::run::RunResult]) -> String {
    let mut s = String::from(
        "## Clock: lockstep (the stage processes)\n\nThe stage binaries under the supervisor \
         on the lockstep clock (`--clock lockstep`): the ethercat stage issues tick k+1 when \
         the tactile, filter and planner stages and this experiment's recorder have \
         acknowledged cycle k (its goal sender at the cycles where it acts); every stamp is \
         the tick's virtual time. The numbers do not \
         depend on the host.\n\n| controller | simulated s after the goal |\n|---|---|\n",
    );
    for r in results {
        s.push_str(&format!(
            "| {} | {:.3} |\n",
            r.controller,
            r.simulated_s.unwrap_or(f64::NAN)
        ));
    }
    s
}
