//! The planner stage replayed: its inputs from a recording (joint states, contact forces,
//! goals), cycle by cycle in recorded order, to the shipped stage's library step
//! ([`PlannerStage`], [`run_library`]) or to an executable that replaces it, across processes in
//! lockstep ([`run_process`]); its outputs (joint commands, planner status, active goal) to the
//! replay's recording and to the comparison.
//!
//! The schedule is the recording's order: a cycle is its joint state with the newest contact
//! force recorded before it (as the planner takes it: the filter computes in parallel, so a
//! lockstep run records the force of cycle k after the planner's outputs of cycle k, and the
//! planner of cycle k steps with that of k-1; none yet: a stale step); a goal is offered after
//! the step of the cycle whose joint state precedes it in the file (the lockstep run offers it
//! right after a step), before the next one.
//!
//! Across processes, per cycle k: its contact force if it is not the one sent before, the joint
//! state of k, the cycle event, then the wait for the joint command of cycle k (bounded: "the
//! stage gave no output for cycle k"). The shipped planner keeps the newest contact force it
//! has read, at any wake (the cycle event or its heartbeat tick), and steps when a joint state
//! comes: the force sent before the joint state is the one it steps with, whenever it woke.
//! A goal is published after its cycle's command, the stage woken by the cycle
//! event, and its acknowledgement (`planner/active_goal` naming it) awaited, bounded, before
//! the next cycle (a stage that does not take goals is noted, not failed). Inputs keep their
//! recorded headers (virtual stamps); outputs are recorded at the virtual time of their cycle
//! (`header.t_produced_ns` too: the stage's publisher stamps its own clock).

use crate::process::{Sandbox, StageProcess};
use crate::recording::{self, Recording};
use crate::{Options, ReplayError};
use std::path::Path;
use std::time::{Duration, Instant};
use touchplan_ipc::registry::{self, RawSample, TopicInfo};
use touchplan_ipc::{
    ActiveGoal, ContactForce, Contract, HasHeader, JointCommand, JointState, PlannerStatus,
    TaskGoal, Topic, topics,
};
use touchplan_kinematics::Chain;
use touchplan_planner::goal::GoalLimits;
use touchplan_planner::stage::{PlannerInputs, PlannerOutputs, PlannerStage};
use touchplan_planner::{Planner, PlannerConfig};
use touchplan_record::file::SampleFile;
use touchplan_runtime::cycle::{CycleStep, CycleTime, Stamp};

/// One cycle of the schedule.
#[derive(Debug, Clone)]
pub struct FeedCycle {
    /// The joint state of cycle k.
    pub joint_state: JointState,
    /// The newest contact force recorded before the joint state (None: none yet, a stale step).
    pub contact: Option<ContactForce>,
    /// Goals offered after this cycle's step.
    pub goals_after: Vec<TaskGoal>,
}

/// The planner's recorded inputs in schedule order, and its recorded outputs.
pub struct Feed {
    /// Goals before the first joint state.
    pub goals_before: Vec<TaskGoal>,
    /// The cycles.
    pub cycles: Vec<FeedCycle>,
    /// Recorded joint commands.
    pub commands: Vec<JointCommand>,
    /// Recorded statuses.
    pub status: Vec<PlannerStatus>,
    /// The recording's metadata and attachments.
    pub recording: Recording,
}

fn info<T: Contract>(t: &Topic<T>) -> &'static TopicInfo {
    registry::info(t).unwrap_or_else(|| unreachable!("every topic is registered"))
}

/// Reads the planner's inputs and outputs from `path`; a recording without joint states or
/// contact forces is an error naming the topic.
pub fn feed(path: &Path) -> Result<Feed, ReplayError> {
    let wanted = [
        info(&topics::JOINT_STATE),
        info(&topics::CONTACT_FORCE),
        info(&topics::TASK_GOAL),
        info(&topics::JOINT_COMMAND),
        info(&topics::PLANNER_STATUS),
    ];
    let mut f = Feed {
        goals_before: Vec::new(),
        cycles: Vec::new(),
        commands: Vec::new(),
        status: Vec::new(),
        recording: Recording {
            path: path.to_path_buf(),
            metadata: Default::default(),
            attachments: Default::default(),
            counts: Vec::new(),
        },
    };
    let (mut cycles, mut before, mut commands, mut status) =
        (Vec::<FeedCycle>::new(), Vec::new(), Vec::new(), Vec::new());
    let mut newest: Option<ContactForce> = None;
    let rec = recording::read(path, &wanted, |m| {
        let s = &m.sample;
        if let Some(js) = s.get::<JointState>() {
            cycles.push(FeedCycle {
                joint_state: js,
                contact: newest,
                goals_after: Vec::new(),
            });
        } else if let Some(cf) = s.get::<ContactForce>() {
            newest = Some(cf);
        } else if let Some(g) = s.get::<TaskGoal>() {
            match cycles.last_mut() {
                Some(c) => c.goals_after.push(g),
                None => before.push(g),
            }
        } else if let Some(c) = s.get::<JointCommand>() {
            commands.push(c);
        } else if let Some(st) = s.get::<PlannerStatus>() {
            status.push(st);
        }
        Ok(())
    })?;
    for t in [info(&topics::JOINT_STATE), info(&topics::CONTACT_FORCE)] {
        if rec.count(t) == 0 {
            return Err(ReplayError::MissingInput {
                path: path.to_path_buf(),
                topic: t.suffix,
                stage: "planner",
            });
        }
    }
    f.goals_before = before;
    f.cycles = cycles;
    f.commands = commands;
    f.status = status;
    f.recording = rec;
    Ok(f)
}

/// The planner stage as the recording's run built it: the planner configuration and robot
/// model from the options, else from the recording (metadata `planner_config`, `planner_urdf`,
/// `planner_base`, `planner_tip`; the attached copies, else the files), else the planner
/// binary's defaults.
pub fn shipped_stage(
    opts: &Options,
    rec: &Recording,
) -> Result<(PlannerStage, String), ReplayError> {
    let meta = |k: &str| rec.metadata.get(k).cloned();
    let text_of = |path: &str| -> Result<String, ReplayError> {
        if let Some(a) = rec.attachments.get(path) {
            return Ok(String::from_utf8_lossy(a).into_owned());
        }
        std::fs::read_to_string(path).map_err(|e| ReplayError::Config(format!("{path}: {e}")))
    };
    // a file given on the command line, else the one the recording names (its attachment),
    // else the shipped default
    let source = |given: &Option<std::path::PathBuf>, key: &str, default: &str| match given {
        Some(p) => {
            let s = p.display().to_string();
            let t =
                std::fs::read_to_string(p).map_err(|e| ReplayError::Config(format!("{s}: {e}")))?;
            Ok::<_, ReplayError>((s, t))
        }
        None => {
            let p = meta(key).unwrap_or_else(|| {
                (touchplan_runtime::cli::default_config(default).display()).to_string()
            });
            let t = text_of(&p)?;
            Ok((p, t))
        }
    };
    let (cfg_path, cfg_text) = source(
        &opts.planner_config,
        "planner_config",
        "config/planner/default.toml",
    )?;
    let config = PlannerConfig::from_toml_str(&cfg_text, &cfg_path)
        .map_err(|e| ReplayError::Config(e.to_string()))?;
    let (urdf_path, urdf_text) = source(&opts.urdf, "planner_urdf", "config/robot/crops9.urdf")?;
    let base = opts
        .base
        .clone()
        .or_else(|| meta("planner_base"))
        .unwrap_or_else(|| "base_link".into());
    let tip = opts
        .tip
        .clone()
        .or_else(|| meta("planner_tip"))
        .unwrap_or_else(|| "tool0".into());
    let chain = Chain::from_urdf_str(&urdf_text, &base, &tip)
        .map_err(|e| ReplayError::Config(format!("{urdf_path}: {e}")))?;
    let limits = GoalLimits::of(&chain, &config);
    let planner = Planner::new(chain, &config)
        .map_err(|e| ReplayError::Config(format!("{cfg_path}: {e}")))?;
    Ok((
        PlannerStage::new(planner, limits, &config),
        format!("{cfg_path} ({urdf_path}, {base} -> {tip})"),
    ))
}

/// The replay's outputs as they come: written to the new recording (inputs as fed, outputs at
/// the virtual time of their cycle) and kept for the comparison.
pub struct Sink {
    file: SampleFile,
    /// Replayed joint commands.
    pub commands: Vec<JointCommand>,
    /// Replayed statuses.
    pub status: Vec<PlannerStatus>,
    /// Replayed active-goal changes.
    pub active: Vec<ActiveGoal>,
    stamps: [Stamp; 3],
}

impl Sink {
    /// Writes into `file`.
    pub fn new(file: SampleFile) -> Self {
        Self {
            file,
            commands: Vec::new(),
            status: Vec::new(),
            active: Vec::new(),
            stamps: [Stamp::new(); 3],
        }
    }

    fn write<T: Contract>(&mut self, topic: &Topic<T>, v: &T, t: u64) -> Result<(), ReplayError> {
        if let Some(s) = RawSample::new(info(topic), v) {
            self.file.write(&s, t, t)?;
        }
        Ok(())
    }

    /// An input as it was fed (its recorded header).
    pub fn input<T: Contract + HasHeader>(
        &mut self,
        topic: &Topic<T>,
        v: &T,
    ) -> Result<(), ReplayError> {
        let t = v.header().t_produced_ns;
        self.write(topic, v, t)
    }

    /// Stamps `v` as a publisher of the stage would at virtual time `t` (`seq` from 0).
    fn stamped<T: HasHeader>(v: &mut T, stamp: &mut Stamp, t: u64) {
        stamp.stamp(v, CycleTime::new(0, t));
    }

    /// A joint command of the stage, at virtual time `t`.
    pub fn command(&mut self, mut c: JointCommand, t: u64) -> Result<(), ReplayError> {
        Self::stamped(&mut c, &mut self.stamps[0], t);
        self.write(&topics::JOINT_COMMAND, &c, t)?;
        self.commands.push(c);
        Ok(())
    }

    /// A status of the stage, at virtual time `t`.
    pub fn status(&mut self, mut s: PlannerStatus, t: u64) -> Result<(), ReplayError> {
        Self::stamped(&mut s, &mut self.stamps[1], t);
        self.write(&topics::PLANNER_STATUS, &s, t)?;
        self.status.push(s);
        Ok(())
    }

    /// An active-goal change of the stage, at virtual time `t`.
    pub fn active_goal(&mut self, mut a: ActiveGoal, t: u64) -> Result<(), ReplayError> {
        Self::stamped(&mut a, &mut self.stamps[2], t);
        self.write(&topics::ACTIVE_GOAL, &a, t)?;
        self.active.push(a);
        Ok(())
    }

    /// Closes the file.
    pub fn finish(self) -> Result<(Vec<JointCommand>, Vec<PlannerStatus>), ReplayError> {
        self.file.finish()?;
        Ok((self.commands, self.status))
    }
}

/// The shipped stage's library step fed the schedule: the replay in this process.
pub fn run_library(
    feed: &Feed,
    stage: &mut PlannerStage,
    sink: &mut Sink,
) -> Result<(), ReplayError> {
    let offer = |stage: &mut PlannerStage, sink: &mut Sink, g: &TaskGoal, t: u64| {
        sink.input(&topics::TASK_GOAL, g)?;
        let _ = stage.offer(g);
        if let Some(a) = stage.take_goal_change() {
            sink.active_goal(a, t)?;
        }
        Ok::<(), ReplayError>(())
    };
    for g in &feed.goals_before {
        offer(stage, sink, g, g.header.t_produced_ns)?;
    }
    let mut inputs = PlannerInputs::default();
    let mut out = PlannerOutputs::default();
    let mut sent_contact: Option<(u64, u64)> = None;
    for c in &feed.cycles {
        let js = &c.joint_state;
        let t = js.header.t_produced_ns;
        if let Some(cf) = &c.contact
            && sent_contact != Some((cf.header.cycle, cf.header.seq))
        {
            sink.input(&topics::CONTACT_FORCE, cf)?;
            sent_contact = Some((cf.header.cycle, cf.header.seq));
        }
        sink.input(&topics::JOINT_STATE, js)?;
        inputs.joint_state = *js;
        inputs.contacts = c.contact;
        inputs.kept = None;
        stage.step(
            CycleTime::new(js.header.cycle, js.header.t_cycle_ns),
            &inputs,
            &mut out,
        );
        if let Some(cmd) = out.command {
            sink.command(cmd, t)?;
        }
        if let Some(s) = out.status {
            sink.status(s, t)?;
        }
        if let Some(a) = out.active_goal {
            sink.active_goal(a, t)?;
        }
        for g in &c.goals_after {
            offer(stage, sink, g, t)?;
        }
    }
    Ok(())
}

/// How long the cross-process replay waits.
#[derive(Debug, Clone, Copy)]
pub struct Waits {
    /// For the stage to report Ready.
    pub ready: Duration,
    /// For the joint command of a cycle.
    pub output: Duration,
    /// For a goal's acknowledgement.
    pub goal_ack: Duration,
}

/// Notes of a cross-process replay (things that are not faults).
#[derive(Debug, Default)]
pub struct ProcessNotes {
    /// Goals the stage did not acknowledge in time.
    pub unacknowledged_goals: Vec<u64>,
    /// The sandbox the stage ran in (removed by now).
    pub sandbox: Option<touchplan_ipc::IoxSettings>,
}

fn port<E: std::fmt::Display>(what: &'static str) -> impl Fn(E) -> ReplayError {
    move |e| ReplayError::Stage(format!("{what}: {e}"))
}

/// The executable `exe args` (in `workdir`, None: this one's) in a sandbox of its own, fed the schedule in lockstep across
/// processes (see the module documentation).
pub fn run_process(
    feed: &Feed,
    exe: &Path,
    args: &[String],
    workdir: Option<&Path>,
    waits: Waits,
    sink: &mut Sink,
) -> Result<ProcessNotes, ReplayError> {
    let sandbox = Sandbox::new()?;
    let ns = sandbox.namespace.clone();
    let node = touchplan_runtime::create_node("replay", &sandbox.settings).map_err(port("node"))?;
    // Inputs, events, the roster (this process speaks for the stages producing the inputs).
    let mut js_pub = topics::JOINT_STATE
        .publisher(&node, &ns)
        .map_err(port("joint state"))?;
    let mut cf_pub =
        (topics::CONTACT_FORCE.publisher(&node, &ns)).map_err(port("contact force"))?;
    let mut goal_pub = topics::TASK_GOAL
        .publisher(&node, &ns)
        .map_err(port("goal"))?;
    let cycle_ev = topics::CYCLE
        .notifier(&node, &ns)
        .map_err(port("cycle event"))?;
    let contact_ev =
        (topics::CONTACT_FORCE_EVENT.notifier(&node, &ns)).map_err(port("contact event"))?;
    let roster = crate::process::publish_roster(&node, &ns, &["ethercat", "filter"])?;
    // Outputs, opened before the stage starts: nothing it sends is missed.
    let commands = (topics::JOINT_COMMAND.subscriber(&node, &ns, 16)).map_err(port("commands"))?;
    let status = (topics::PLANNER_STATUS.subscriber(&node, &ns, 16)).map_err(port("status"))?;
    let active = (topics::ACTIVE_GOAL.subscriber(&node, &ns, 8)).map_err(port("active goal"))?;
    let beats = (topics::HEARTBEAT.subscriber(&node, &ns, 256)).map_err(port("heartbeats"))?;
    let mut stage = StageProcess::spawn(exe, args, workdir, &sandbox, "warn")?;
    crate::process::wait_ready(&beats, &mut stage, &roster, waits.ready)?;
    let mut notes = ProcessNotes {
        sandbox: Some(sandbox.settings.clone()),
        ..Default::default()
    };
    // The outputs received so far, each at the virtual time of its cycle.
    let mut time_of = std::collections::BTreeMap::<u64, u64>::new();
    let drain = |sink: &mut Sink,
                 time_of: &std::collections::BTreeMap<u64, u64>,
                 acked: &mut Vec<u64>|
     -> Result<(), ReplayError> {
        let t = |cycle: u64| {
            time_of
                .get(&cycle)
                .or_else(|| time_of.values().next_back())
                .copied()
                .unwrap_or(0)
        };
        while let Some(s) = status.next().map_err(port("status"))? {
            sink.status(s, t(s.header.cycle))?;
        }
        while let Some(a) = active.next().map_err(port("active goal"))? {
            acked.push(a.goal.goal_id);
            sink.active_goal(a, t(a.header.cycle))?;
        }
        Ok(())
    };
    let mut acked = Vec::new();
    let mut publish_goal = |g: &TaskGoal,
                            sink: &mut Sink,
                            time_of: &std::collections::BTreeMap<u64, u64>,
                            acked: &mut Vec<u64>,
                            stage: &mut StageProcess|
     -> Result<(), ReplayError> {
        sink.input(&topics::TASK_GOAL, g)?;
        goal_pub.send_unstamped(*g).map_err(port("goal"))?;
        touchplan_ipc::notify(&cycle_ev).map_err(port("cycle event"))?;
        let t0 = Instant::now();
        loop {
            drain(sink, time_of, acked)?;
            if acked.contains(&g.goal_id) {
                return Ok(());
            }
            stage.check_alive()?;
            if t0.elapsed() > waits.goal_ack {
                notes.unacknowledged_goals.push(g.goal_id);
                return Ok(());
            }
            std::thread::sleep(Duration::from_micros(100));
        }
    };
    for g in &feed.goals_before {
        publish_goal(g, sink, &time_of, &mut acked, &mut stage)?;
    }
    let mut sent_contact: Option<(u64, u64)> = None;
    for (n, c) in feed.cycles.iter().enumerate() {
        let js = c.joint_state;
        let k = js.header.cycle;
        time_of.insert(k, js.header.t_produced_ns);
        if n % 256 == 0 {
            // a roster the stage subscribed to late reaches it (iceoryx2 hands the history
            // over inside a send or here only)
            roster.update_connections().map_err(port("roster"))?;
        }
        if let Some(cf) = c.contact
            && sent_contact != Some((cf.header.cycle, cf.header.seq))
        {
            sink.input(&topics::CONTACT_FORCE, &cf)?;
            cf_pub.send_unstamped(cf).map_err(port("contact force"))?;
            // observers (a recorder, a bridge) are woken by it; the planner is not
            touchplan_ipc::notify(&contact_ev).map_err(port("contact event"))?;
            sent_contact = Some((cf.header.cycle, cf.header.seq));
        }
        sink.input(&topics::JOINT_STATE, &js)?;
        js_pub.send_unstamped(js).map_err(port("joint state"))?;
        touchplan_ipc::notify(&cycle_ev).map_err(port("cycle event"))?;
        // A joint state without bus inputs is no measurement: no command is due.
        if js.flags & JointState::INPUTS_STALE == 0 {
            let t0 = Instant::now();
            'wait: loop {
                while let Some(cmd) = commands.next().map_err(port("commands"))? {
                    let t = time_of
                        .get(&cmd.header.cycle)
                        .copied()
                        .unwrap_or(js.header.t_produced_ns);
                    sink.command(cmd, t)?;
                    if cmd.header.cycle == k {
                        break 'wait;
                    }
                }
                drain(sink, &time_of, &mut acked)?;
                stage.check_alive()?;
                if t0.elapsed() > waits.output {
                    return Err(ReplayError::NoOutput {
                        cycle: k,
                        topic: info(&topics::JOINT_COMMAND).suffix,
                        waited: waits.output,
                    });
                }
                std::thread::sleep(Duration::from_micros(20));
            }
        }
        // the statuses so far (the stage's buffer holds 16)
        drain(sink, &time_of, &mut acked)?;
        for g in &c.goals_after {
            publish_goal(g, sink, &time_of, &mut acked, &mut stage)?;
        }
    }
    // the last statuses
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(50) {
        drain(sink, &time_of, &mut acked)?;
        std::thread::sleep(Duration::from_millis(1));
    }
    stage.stop();
    drop((js_pub, cf_pub, roster));
    Ok(notes)
}
