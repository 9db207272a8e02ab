//! An experiment in one process, in lockstep, faster than real time: the stages' libraries wired
//! exactly as the stage binaries wire them, without IPC, one 1 ms cycle after the other (virtual
//! time everywhere, so the numbers do not depend on how busy the host is).
//!
//! ```text
//! ethercat EthercatStage::prepare(k, command k-1) -> ProcessDataOut k
//!   -> touchplan_sim::Sim::step (drives, bands, tactile sensor models) -> ProcessDataIn k + CAN
//!   -> ethercat EthercatStage::step -> JointState k
//! CAN frames -> per module (by CAN id) tactile TactileStage::step (orientation from the
//!   newest joint state) -> TactileSample
//! planner PlannerStage::step(JointState k, ContactForce k-1) -> JointCommand k -> applied at k+1
//! filter ContactStage::step(JointState k, newest samples) -> ContactForce k   (eq. (35)),
//!   in parallel with the planner (off the critical path: the planner of cycle k+1 uses it)
//! ```
//!
//! The tactile, filter and planner steps are the stages' own [`CycleStep`] implementations,
//! the ones their binaries run (nothing of a main is copied here); messages passed between them
//! are stamped as their publishers would stamp them ([`Stamp`]), with the virtual time. The
//! goal goes to the planner as a `TaskGoal` through [`PlannerStage::offer`], as from
//! `planner/goal`.
//!
//! Used for the scenes the stage binaries cannot run yet (several tactile modules: the tactile
//! stage handles one module per process) and by the tests, which need many short runs.

use crate::config::GoalFile;
use nalgebra::Vector3;
use std::path::Path;
use touchplan_drive::AxisOutputs;
use touchplan_ethercat::backend::ExchangeStatus;
use touchplan_ethercat::config::EthercatConfig;
use touchplan_ethercat::cycle::CycleConfig;
use touchplan_ethercat::stage::{BusReading, EthercatOutputs, EthercatStage};
use touchplan_filter::ContactFilterConfig;
use touchplan_filter::stage::{ContactStage, FilterInputs, FilterOutputs};
use touchplan_ipc::Contract;
use touchplan_ipc::registry::{self, RawSample, topics};
use touchplan_ipc::services::Topic;
use touchplan_ipc::{
    ContactForce, JointCommand, JointState, MAX_CONTACTS, MAX_JOINTS, MAX_WAYPOINTS, PowerCommand,
    ProcessDataOut, SimControl, TactileSample, TaskGoal,
};
use touchplan_kinematics::JointVector;
use touchplan_planner::active_goal::Offer;
use touchplan_planner::goal::GoalLimits;
use touchplan_planner::stage::{PlannerInputs, PlannerOutputs, PlannerStage};
use touchplan_planner::{Planner, PlannerConfig, PlannerStatus};
use touchplan_report::{Run, Series, run::EePoint, run::Goal};
use touchplan_runtime::cycle::{CycleStep, CycleTime, Stamp};
use touchplan_sim::{Sim, SimConfig};
use touchplan_tactile::Module;
use touchplan_tactile::stage::{TactileInputs, TactileOutputs, TactileStage, raw_frame};

/// Errors setting up or running a lockstep run.
#[derive(Debug, thiserror::Error)]
pub enum LockstepError {
    /// A configuration did not load.
    #[error("{what}: {reason}")]
    Config {
        /// Which file or part.
        what: String,
        /// Why.
        reason: String,
    },
}

fn cfg_err(what: impl Into<String>, e: impl std::fmt::Display) -> LockstepError {
    LockstepError::Config {
        what: what.into(),
        reason: e.to_string(),
    }
}

/// A sim command at a time after the goal (e.g. take the band out: `SimControl::OBSTACLE`).
#[derive(Clone, Copy, Debug)]
pub struct Event {
    /// Seconds after the goal.
    pub after_goal_s: f64,
    /// The command.
    pub control: SimControl,
}

/// Everything a run needs.
#[derive(Clone)]
pub struct Scene {
    /// The sim (robot, drives, bands, tactile modules, start configuration).
    pub sim: SimConfig,
    /// The ethercat stage's configuration.
    pub ethercat: EthercatConfig,
    /// The tactile stage's module per contact module id (the sim's modules in the same order).
    pub modules: Vec<Module>,
    /// The filter stage's configuration.
    pub filter: ContactFilterConfig,
    /// The planner.
    pub planner: PlannerConfig,
    /// The goal (published `start_after_s` after the drives are enabled).
    pub goal: GoalFile,
    /// Simulated time after the goal (s).
    pub duration_s: f64,
    /// Sim commands during the run.
    pub events: Vec<Event>,
}

impl Scene {
    /// A scene from files, paths relative to `root` (the repository root): the sim
    /// configuration, the planner configuration and the goal; the ethercat
    /// (`config/ethercat/sim.toml`) and filter (`config/filter/default.toml`) configurations of
    /// the default launch; the tactile modules the sim loads.
    pub fn load(
        root: &Path,
        sim: &Path,
        planner: &Path,
        goal: &Path,
        duration_s: f64,
    ) -> Result<Scene, LockstepError> {
        let sim = SimConfig::load_with_base(root.join(sim), root)
            .map_err(|e| cfg_err(sim.display().to_string(), e))?;
        let ecat_path = root.join("config/ethercat/sim.toml");
        let ethercat = EthercatConfig::load_with_base(&ecat_path, root)
            .map_err(|e| cfg_err(ecat_path.display().to_string(), e))?;
        let filter_path = root.join("config/filter/default.toml");
        let filter = ContactFilterConfig::from_toml_file(&filter_path)
            .map_err(|e| cfg_err(filter_path.display().to_string(), e))?;
        let planner_cfg = PlannerConfig::load(&root.join(planner))
            .map_err(|e| cfg_err(planner.display().to_string(), e))?;
        let goal = GoalFile::load(&root.join(goal)).map_err(|e| cfg_err("goal", e))?;
        let modules = sim.modules();
        Ok(Scene {
            sim,
            ethercat,
            modules,
            filter,
            planner: planner_cfg,
            goal,
            duration_s,
            events: Vec::new(),
        })
    }
}

/// One cycle's record (from the goal's cycle on).
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    /// Seconds since the goal.
    pub t: f64,
    /// |F_sen| each module estimated (newest reading), N.
    pub force: [f64; MAX_CONTACTS],
    /// The sim's true force on each cover, N.
    pub force_true: [f64; MAX_CONTACTS],
    /// Measured q_dot^T q_dot.
    pub q_dot_sq: f64,
    /// Largest measured |q_dot_i|.
    pub joint_speed: f64,
    /// Measured tip w and desired w_d (planner).
    pub w: [f64; 3],
    /// Desired tip.
    pub w_d: [f64; 3],
    /// Distance of the true tip from the goal's line, m.
    pub line_deviation: f64,
    /// The planner's status.
    pub status: PlannerStatus,
    /// The sim's (true) joint positions, chain order.
    pub q: JointVector,
}

/// A whole run.
pub struct Trace {
    /// Per cycle from the goal on.
    pub samples: Vec<Sample>,
    /// The line: from the tip when the goal was sent through the goal's way-points.
    pub line: Vec<[f64; 3]>,
    /// Number of tactile modules.
    pub modules: usize,
}

impl Trace {
    /// The run as the report's [`Run`] (force of module `module`), so that its figures and
    /// metrics apply.
    pub fn to_run(&self, label: &str, module: usize) -> Run {
        let series = |f: &dyn Fn(&Sample) -> f64| Series {
            t: self.samples.iter().map(|s| s.t).collect(),
            v: self.samples.iter().map(f).collect(),
        };
        Run {
            label: label.to_string(),
            force: series(&|s| s.force[module]),
            contact_force: series(&|s| s.status.contacts[module].force),
            q_dot_sq: series(&|s| s.q_dot_sq),
            joint_speed: series(&|s| s.joint_speed),
            ee: self
                .samples
                .iter()
                .map(|s| EePoint {
                    t: s.t,
                    w: s.w,
                    w_d: s.w_d,
                })
                .collect(),
            goal: Some(Goal {
                t: 0.0,
                waypoints: self.line[1..].to_vec(),
                durations: Vec::new(),
            }),
            ..Default::default()
        }
    }
}

/// One tactile module's stage (the tactile binary runs one per process) and the CAN ids it
/// takes.
struct ModulePath {
    stage: TactileStage,
    ids: [u32; 2],
    stamp: Stamp,
}

/// The tactile binary's default `--joint-state-max-age-ms` (20 ms).
const JS_MAX_AGE_NS: u64 = 20_000_000;

/// The filter binary's default `--stale-ms` (12 ms).
const FILTER_STALE_NS: u64 = 12_000_000;

/// A `TaskGoal` of way-points `waypoints` with `durations` (or, without, at `max_speed`), as a
/// client sends it on `planner/goal`.
pub fn task_goal(waypoints: &[[f64; 3]], durations: &[f64], max_speed: f64) -> TaskGoal {
    let mut g = TaskGoal {
        goal_id: 1,
        count: waypoints.len().min(MAX_WAYPOINTS) as u32,
        ..Default::default()
    };
    for (d, w) in g.waypoints.iter_mut().zip(waypoints) {
        *d = *w;
    }
    if durations.is_empty() {
        g.max_speed = max_speed;
    } else {
        for (d, t) in g.durations.iter_mut().zip(durations) {
            *d = *t;
        }
    }
    g
}

/// Hands `v` to `tap` as a sample of `topic`.
fn emit<T: Contract>(tap: &mut dyn FnMut(RawSample), topic: &Topic<T>, v: &T) {
    if let Some(s) = registry::info(topic).and_then(|t| RawSample::new(t, v)) {
        tap(s);
    }
}

fn distance_to_polyline(p: &Vector3<f64>, line: &[[f64; 3]]) -> f64 {
    touchplan_report::metrics::polyline_distance([p.x, p.y, p.z], line)
}

/// Runs `scene`: see the module docs. The goal goes out `start_after_s` after the drives are
/// enabled; the run ends `duration_s` after it.
///
/// The tactile stages get the CAN frames from the first joint state on (the sim's first
/// exchange carries a reading, before the ethercat stage has published anything). A tactile
/// stage process publishes that reading ORIENTATION_STALE (without gravity compensation) and
/// the filter takes no force from it (a stale contact for that cycle); before that rule it was
/// filtered as a force, on link 6 of the two-contact scene several newtons at the start. These
/// runs skip the reading instead of modelling the stale cycle.
pub fn run(scene: &Scene) -> Result<Trace, LockstepError> {
    run_tapped(scene, &mut |_| {})
}

/// [`run`], handing every message to `tap` as its publisher would send it (stamped with the
/// virtual time, in the order of the cycle: the supervisor's power refresh, sim commands, the
/// tactile samples, the joint state, the contact force, the joint command, the planner status,
/// a changed active goal, the goal): the lockstep recording ([`crate::recording`]).
pub fn run_tapped(scene: &Scene, tap: &mut dyn FnMut(RawSample)) -> Result<Trace, LockstepError> {
    const DT_NS: u64 = 1_000_000;
    let mut sim = Sim::new(&scene.sim, scene.sim.file.seed).map_err(|e| cfg_err("sim", e))?;
    let limits = scene
        .ethercat
        .joint_limits()
        .map_err(|e| cfg_err("ethercat", e))?;
    let mut ecat = EthercatStage::new(&CycleConfig::from_config(&scene.ethercat, &limits))
        .map_err(|e| cfg_err("ethercat cycle", e))?;
    let n = ecat.len();
    let mut reading = BusReading::default();
    let mut ecat_out = EthercatOutputs::default();
    let chain = scene.sim.chain.clone();
    let tip = chain.tip();
    let mut tactile = Vec::new();
    for (i, m) in scene.modules.iter().enumerate() {
        let link = chain.link(&m.config().frame).ok_or_else(|| {
            cfg_err(
                format!("tactile module {i}"),
                format!("frame {:?} is not in the robot model", m.config().frame),
            )
        })?;
        tactile.push(ModulePath {
            stage: TactileStage::new(m, i as u32, chain.clone(), link, JS_MAX_AGE_NS, 0),
            ids: m.wire_format().ids(),
            stamp: Stamp::new(),
        });
    }
    let mut filter = ContactStage::new(&scene.filter, scene.modules.len().max(1), FILTER_STALE_NS)
        .map_err(|e| cfg_err("filter", e))?;
    let limits = GoalLimits::of(&chain, &scene.planner);
    let planner = Planner::new(chain.clone(), &scene.planner).map_err(|e| cfg_err("planner", e))?;
    let mut planner = PlannerStage::new(planner, limits, &scene.planner);
    // the stamps of the publishers of the joint state, the command and the goal
    let (mut js_stamp, mut cmd_stamp, mut goal_stamp) = (Stamp::new(), Stamp::new(), Stamp::new());
    // and of the contact force, the status, the active goal, the power refresh, sim commands
    let (mut cf_stamp, mut status_stamp, mut active_stamp) =
        (Stamp::new(), Stamp::new(), Stamp::new());
    let (mut power_stamp, mut control_stamp) = (Stamp::new(), Stamp::new());
    let mut tactile_in = TactileInputs::default();
    let mut tactile_out = TactileOutputs::default();
    let mut filter_in = FilterInputs::default();
    let mut filter_out = FilterOutputs::default();
    let mut planner_in = PlannerInputs::default();
    let mut planner_out = PlannerOutputs::default();
    let mut newest_contact: Option<ContactForce> = None;

    let mut outputs = [AxisOutputs::default(); MAX_JOINTS];
    let mut command: Option<JointCommand> = None;
    let mut last_js: Option<JointState> = None;
    let mut newest: [Option<TactileSample>; MAX_CONTACTS] = [None; MAX_CONTACTS];
    let mut enabled_at: Option<u64> = None;
    let mut goal_k: Option<u64> = None;
    let mut line: Vec<[f64; 3]> = Vec::new();
    let mut pending_events: Vec<Event> = scene.events.clone();
    pending_events.sort_by(|a, b| a.after_goal_s.total_cmp(&b.after_goal_s));
    let mut next_event = 0;
    let mut samples = Vec::with_capacity((scene.duration_s * 1000.0) as usize + 1);
    let startup_limit = 30_000u64;
    let mut k = 0u64;
    loop {
        k += 1;
        let now = k * DT_NS;
        let tick = CycleTime::of_cycle(k, DT_NS);
        if let Some(g) = goal_k {
            if (k - g) as f64 * 1e-3 > scene.duration_s {
                break;
            }
        } else if k > startup_limit {
            return Err(cfg_err(
                "start-up",
                "the drives were not enabled within 30 s",
            ));
        }
        // supervisor: the dead-man refresh of the relay
        if k % 10 == 1 {
            let mut p = PowerCommand {
                energize: 1,
                timeout_ns: 50_000_000,
                ..Default::default()
            };
            power_stamp.stamp(&mut p, tick);
            emit(tap, &topics::POWER_COMMAND, &p);
            sim.power_command(&p, now);
        }
        if let Some(g) = goal_k {
            while let Some(e) = pending_events.get(next_event) {
                if (k - g) as f64 * 1e-3 < e.after_goal_s {
                    break;
                }
                let mut c = e.control;
                control_stamp.stamp(&mut c, tick);
                emit(tap, &topics::SIM_CONTROL, &c);
                sim.control(&c).map_err(|e| cfg_err("event", e))?;
                next_event += 1;
            }
        }
        ecat.prepare(tick, command.as_ref(), 0, &mut outputs);
        let mut out = ProcessDataOut {
            count: n as u32,
            ..Default::default()
        };
        out.header.cycle = k;
        out.header.t_cycle_ns = now;
        for (d, o) in out.drives.iter_mut().zip(&outputs[..n]) {
            *d = (*o).into();
        }
        let (answer, burst) = sim.step(&out, now);
        // the tactile stages read the frames with the newest joint state they have (k-1), from
        // the first one on (see [`run`])
        tactile_in.joint_state = last_js;
        let frames = if last_js.is_some() {
            burst.frames()
        } else {
            &[]
        };
        for f in frames {
            if let Some(path) = tactile.iter_mut().find(|p| p.ids.contains(&f.id)) {
                tactile_in.frame = Some(raw_frame(f));
                path.stage.step(tick, &tactile_in, &mut tactile_out);
                if let Some(mut s) = tactile_out.sample {
                    path.stamp.stamp(&mut s, tick);
                    emit(tap, &topics::TACTILE, &s);
                    newest[s.module as usize] = Some(s);
                }
            }
        }
        // and look at their data's age once a wake
        tactile_in.frame = None;
        for path in &mut tactile {
            path.stage.step(tick, &tactile_in, &mut tactile_out);
            if let Some(mut s) = tactile_out.stale {
                path.stamp.stamp(&mut s, tick);
                emit(tap, &topics::TACTILE, &s);
                newest[s.module as usize] = Some(s);
            }
        }
        for (i, d) in reading.inputs.iter_mut().zip(&answer.drives[..n]) {
            *i = (*d).into();
        }
        reading.status = ExchangeStatus {
            working_counter_ok: true,
            powered: answer.flags & touchplan_ipc::ProcessDataIn::POWERED != 0,
        };
        ecat.step(tick, &reading, &mut ecat_out);
        let mut js = ecat_out.joint_state;
        js_stamp.stamp(&mut js, tick);
        emit(tap, &topics::JOINT_STATE, &js);
        last_js = Some(js);
        // planner stage, woken by cycle k, with the newest contact force: the filter's of cycle
        // k-1 (the filter is woken by the same cycle and computes in parallel, after the
        // planner where they share a CPU; the planner does not wait for it)
        planner_in.joint_state = js;
        planner_in.contacts = newest_contact;
        planner.step(tick, &planner_in, &mut planner_out);
        if let Some(mut cmd) = planner_out.command {
            cmd_stamp.stamp(&mut cmd, tick);
            emit(tap, &topics::JOINT_COMMAND, &cmd);
            command = Some(cmd);
        }
        if let Some(mut st) = planner_out.status {
            status_stamp.stamp(&mut st, tick);
            emit(tap, &topics::PLANNER_STATUS, &st);
        }
        if let Some(mut a) = planner_out.active_goal {
            active_stamp.stamp(&mut a, tick);
            emit(tap, &topics::ACTIVE_GOAL, &a);
        }
        // filter stage, woken by cycle k: its force is the planner's at k+1 (recorded after the
        // planner's outputs, in the order of the dataflow)
        filter_in.joint_state = js;
        filter_in.samples = newest;
        filter.step(tick, &filter_in, &mut filter_out);
        let mut cf = filter_out.contact_force;
        cf_stamp.stamp(&mut cf, tick);
        emit(tap, &topics::CONTACT_FORCE, &cf);
        newest_contact = Some(cf);
        let (Some(_), Some(o)) = (planner_out.command, planner_out.planner) else {
            continue;
        };
        if enabled_at.is_none() && js.flags & JointState::ENABLED != 0 {
            enabled_at = Some(k);
        }
        if goal_k.is_none()
            && let Some(e) = enabled_at
            && (k - e) as f64 * 1e-3 >= scene.goal.start_after_s
        {
            let mut g = task_goal(
                &scene.goal.waypoints,
                &scene.goal.durations,
                scene.planner.trajectory.max_speed,
            );
            goal_stamp.stamp(&mut g, tick);
            emit(tap, &topics::TASK_GOAL, &g);
            match planner.offer(&g) {
                Offer::Accepted(_) => {}
                Offer::Refused(code, why) => {
                    return Err(cfg_err(
                        "goal",
                        format!("refused ({}): {why}", code.as_str()),
                    ));
                }
                Offer::AlreadyHandled => return Err(cfg_err("goal", "handled before")),
            }
            if let Some(mut a) = planner.take_goal_change() {
                active_stamp.stamp(&mut a, tick);
                emit(tap, &topics::ACTIVE_GOAL, &a);
            }
            goal_k = Some(k);
            line.push(o.w_d.into());
            line.extend(scene.goal.waypoints.iter().copied());
        }
        let Some(g) = goal_k else {
            continue;
        };
        let frames = chain.forward(sim.joint_positions());
        let w_true = frames.point(&tip, &Vector3::zeros());
        let mut sample = Sample {
            t: (k - g) as f64 * 1e-3,
            force: [0.0; MAX_CONTACTS],
            force_true: [0.0; MAX_CONTACTS],
            q_dot_sq: 0.0,
            joint_speed: 0.0,
            w: o.w.into(),
            w_d: o.w_d.into(),
            line_deviation: distance_to_polyline(&w_true, &line),
            status: o.status,
            q: *sim.joint_positions(),
        };
        for i in 0..n {
            let v = js.velocity[i];
            sample.q_dot_sq += v * v;
            sample.joint_speed = sample.joint_speed.max(v.abs());
        }
        for (m, s) in newest.iter().enumerate().take(MAX_CONTACTS) {
            sample.force[m] = s.map_or(0.0, |s| Vector3::from(s.force_world).norm());
            sample.force_true[m] = sim.cover_force_world(m).norm();
        }
        samples.push(sample);
    }
    Ok(Trace {
        samples,
        line,
        modules: scene.modules.len(),
    })
}
