//! `touchplan-planner`: the planner stage. Woken by the contact force of cycle k (with the joint
//! state of cycle k), it runs one planner step (RMRC eq. (8) with the configured tactile
//! controller) and publishes the joint command of cycle k and a planner status.
//!
//! If the contact force of a cycle does not come within `--contact-wait-us` of the cycle's
//! start (the filter stage is slow or gone), the planner steps anyway with the contacts marked
//! stale: it keeps the trajectory, flags CONTACT_STALE and invents no force. Starting (or
//! restarting) mid-motion it takes the current joint state as its start, so the commanded
//! velocity has no jump.
#![forbid(unsafe_code)]

use anyhow::Context;
use clap::Parser;
use nalgebra::Vector3;
use std::path::PathBuf;
use touchplan_ipc::exit::ConfigContext;
use touchplan_ipc::trust::Trust;
use touchplan_ipc::{
    Contact, ContactForce, JointCommand, JointState, MAX_JOINTS, Stage, StageState, Wake,
    cli::CommonArgs, monotonic_ns, topics,
};
use touchplan_kinematics::Chain;
use touchplan_planner::active_goal::{GoalFollower, Offer};
use touchplan_planner::goal::GoalLimits;
use touchplan_planner::{ContactState, JointVector, Planner, PlannerConfig, PlannerInput};

#[global_allocator]
static ALLOC: touchplan_ipc::alloc::CyclicAlloc = touchplan_ipc::alloc::CyclicAlloc;

#[derive(Parser)]
#[command(
    version,
    about = "Planner stage: RMRC with tactile feedback, one step per cycle"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Robot model.
    #[arg(long, default_value_os_t = touchplan_ipc::cli::default_config("config/robot/crops9.urdf"))]
    urdf: PathBuf,
    /// Base link of the chain.
    #[arg(long, default_value = "base_link")]
    base: String,
    /// Tip link of the chain (the end effector).
    #[arg(long, default_value = "tool0")]
    tip: String,
    /// How long after a cycle's start to wait for its contact force before stepping without it.
    #[arg(long, default_value_t = 500)]
    contact_wait_us: u64,
}

fn joints(js: &JointState) -> (JointVector, JointVector) {
    let n = (js.count as usize).min(MAX_JOINTS);
    let mut q = JointVector::zeros();
    let mut qd = JointVector::zeros();
    for i in 0..n {
        q[i] = js.position[i];
        qd[i] = js.velocity[i];
    }
    (q, qd)
}

struct Runner {
    planner: Planner,
    input: PlannerInput,
    goals: GoalFollower,
    /// The goal an earlier instance followed (from the supervisor), taken before the first step.
    kept: touchplan_ipc::Subscriber<touchplan_ipc::ActiveGoal>,
    commands: touchplan_ipc::Publisher<JointCommand>,
    status: touchplan_ipc::Publisher<touchplan_ipc::PlannerStatus>,
    active_goal: touchplan_ipc::Publisher<touchplan_ipc::ActiveGoal>,
    trust: Trust,
    last_cycle: Option<u64>,
    stale_runs: u64,
}

impl Runner {
    /// One step for the joint state of cycle k, with its contact force if it came. A joint
    /// state without fresh bus inputs (INPUTS_STALE: no drive has answered yet, or this cycle's
    /// exchange failed) is not a measurement: no step, no command (the ethercat stage counts the
    /// miss and holds), and the planner never starts from it.
    fn step(&mut self, js: &JointState, contacts: Option<&ContactForce>) -> anyhow::Result<()> {
        if js.flags & JointState::INPUTS_STALE != 0 {
            return Ok(());
        }
        let t0 = monotonic_ns();
        let (q, q_dot) = joints(js);
        let k = js.header.cycle;
        if self.last_cycle.is_none() {
            self.planner.start_from(&q, &q_dot);
            // A goal an earlier instance was following continues from here.
            if let Some(kept) = self.kept.latest_trusted(&self.trust)?
                && let Err(e) = self.goals.resume(&kept, &mut self.planner)
            {
                tracing::warn!(goal = kept.goal.goal_id, "cannot resume the kept goal: {e}");
            }
        }
        let dt = match self.last_cycle {
            Some(prev) if k > prev => (k - prev) as f64 * 1e-3,
            _ => 1e-3,
        };
        self.last_cycle = Some(k);
        self.input.dt = dt;
        self.input.q = q;
        self.input.q_dot = q_dot;
        let mut stale = contacts.is_none();
        let mut newest_source = 0u64;
        for (i, slot) in self.input.contacts.iter_mut().enumerate() {
            slot.force = Vector3::zeros();
            slot.state = ContactState::Absent;
            slot.sensor_point = None;
            let Some(cf) = contacts else {
                slot.state = ContactState::Stale;
                continue;
            };
            if i >= cf.count as usize {
                continue;
            }
            let c = &cf.contacts[i];
            newest_source = newest_source.max(c.source_t_ns);
            if c.flags & Contact::VALID != 0 {
                slot.state = ContactState::Fresh;
                // F_p: eq. (35) applied by the filter stage (F_p = F_sen where it is off)
                slot.force = Vector3::from(c.force_p);
                // the module's contact point (eq. (7) where it resolves it, else its fixed point)
                slot.sensor_point = Some(Vector3::from(c.contact_point));
            } else if c.flags & Contact::STALE != 0 {
                slot.state = ContactState::Stale;
                stale = true;
            }
        }
        let out = self.planner.step(&self.input);
        self.goals.after_step(&self.planner);
        if stale {
            self.stale_runs += 1;
        }
        let dof = self.planner.chain().dof();
        let mut cmd = JointCommand {
            count: dof as u32,
            mode: JointCommand::VELOCITY,
            ..Default::default()
        };
        cmd.header.cycle = k;
        cmd.header.t_cycle_ns = js.header.t_cycle_ns;
        for i in 0..dof {
            cmd.velocity[i] = out.q_dot[i];
            cmd.position[i] = out.q_cmd[i];
        }
        self.commands.send(cmd)?;

        let st = &out.status;
        let mut s = touchplan_ipc::PlannerStatus {
            controller: st.mode as u32,
            active_contacts: u32::from(st.active_contacts),
            task_error: st.task_error,
            w: out.w.into(),
            w_d: out.w_d.into(),
            q_dot_sq: out.q_dot.norm_squared(),
            ..Default::default()
        };
        s.header.cycle = k;
        s.header.t_cycle_ns = js.header.t_cycle_ns;
        if let Some(cf) = contacts {
            s.contact_cycle = cf.header.cycle;
            if newest_source > 0 {
                s.contact_age_ns = js.header.t_cycle_ns.saturating_sub(newest_source);
            }
        }
        self.goals.fill_status(&mut s, &self.planner);
        if stale {
            s.flags |= touchplan_ipc::PlannerStatus::CONTACT_STALE;
        }
        if st.limiter_active {
            s.flags |= touchplan_ipc::PlannerStatus::LIMITER_ACTIVE;
        }
        if st.trajectory_done {
            s.flags |= touchplan_ipc::PlannerStatus::TRAJECTORY_DONE;
        }
        if st.task_relaxed {
            s.flags |= touchplan_ipc::PlannerStatus::TASK_RELAXED;
        }
        for (i, c) in st
            .contacts
            .iter()
            .enumerate()
            .take(touchplan_ipc::MAX_CONTACTS)
        {
            s.k_n[i] = c.k_n;
            s.u_n[i] = c.u_n;
            s.force[i] = c.force;
            s.t_t[i] = c.t_t;
            if let Some(k) = c.stiffness {
                s.stiffness[i] = k;
                s.stiffness_valid |= 1 << i;
            }
        }
        s.compute_ns = monotonic_ns().saturating_sub(t0);
        self.status.send(s)?;
        self.publish_goal_change(k)?;
        Ok(())
    }

    /// The active goal on `planner/active_goal` if it changed (the supervisor keeps it).
    fn publish_goal_change(&mut self, cycle: u64) -> anyhow::Result<()> {
        if let Some(mut g) = self.goals.take_change() {
            g.header.cycle = cycle;
            self.active_goal.send(g)?;
        }
        Ok(())
    }

    /// A goal from `planner/goal`: accepted, refused (with the code in the status), or
    /// handled before.
    fn offer(&mut self, g: &touchplan_ipc::TaskGoal) -> anyhow::Result<()> {
        match self.goals.offer(g, &mut self.planner) {
            Offer::AlreadyHandled => {}
            Offer::Accepted(n) => tracing::info!(goal = g.goal_id, waypoints = n, "new goal"),
            Offer::Refused(code, why) => {
                // A flood of bad goals must not become a log line per cycle: the first, then
                // every power of two.
                let refused = self.goals.refused_goals();
                if refused.is_power_of_two() {
                    tracing::warn!(
                        goal = g.goal_id,
                        reason = code.as_str(),
                        refused,
                        "goal refused: {why}"
                    );
                }
            }
        }
        let cycle = self.last_cycle.unwrap_or(0);
        self.publish_goal_change(cycle)
    }
}

fn main() -> std::process::ExitCode {
    touchplan_ipc::exit::main_with(run)
}

fn run() -> anyhow::Result<()> {
    let args: Args = touchplan_ipc::exit::parse_args();
    args.common.init_logging("planner");
    let ns = args.common.namespace()?;
    let path = args
        .common
        .config
        .clone()
        .unwrap_or_else(|| touchplan_ipc::cli::default_config("config/planner/default.toml"));
    let config = PlannerConfig::load(&path).config_error()?;
    let chain = Chain::from_urdf_file(&args.urdf, &args.base, &args.tip)
        .with_context(|| format!("loading {}", args.urdf.display()))
        .config_error()?;
    let limits = GoalLimits::of(&chain, &config);
    let planner = Planner::new(chain, &config)
        .with_context(|| format!("{}", path.display()))
        .config_error()?;

    let mut stage = Stage::builder("planner").namespace(ns.clone()).create()?;
    let node = stage.node();
    let joint_state = topics::JOINT_STATE.subscriber(node, &ns, 1)?;
    let contact = topics::CONTACT_FORCE.subscriber(node, &ns, 4)?;
    let goals = topics::TASK_GOAL.subscriber(node, &ns, 8)?;
    let kept = topics::KEPT_GOAL.subscriber(node, &ns, 4)?;
    let trust = Trust::open(node, &ns)?;
    let cycle = topics::CYCLE.listener(node, &ns)?;
    let contact_event = topics::CONTACT_FORCE_EVENT.listener(node, &ns)?;
    // A warm standby waits here until the supervisor promotes it (its twin died).
    if !stage.standby()? {
        stage.shutdown();
        return Ok(());
    }
    let node = stage.node();
    let mut runner = Runner {
        input: planner.input_template(),
        planner,
        goals: GoalFollower::new(limits, config.trajectory.max_accel),
        kept,
        commands: topics::JOINT_COMMAND.publisher(node, &ns)?,
        status: topics::PLANNER_STATUS.publisher(node, &ns)?,
        active_goal: topics::ACTIVE_GOAL.publisher(node, &ns)?,
        trust,
        last_cycle: None,
        stale_runs: 0,
    };
    stage.attach(&cycle)?;
    stage.attach(&contact_event)?;
    stage.ready()?;
    tracing::info!(
        config = %path.display(),
        controller = ?runner.planner.mode(),
        dof = runner.planner.chain().dof(),
        "planner stage ready"
    );

    let wait_ns = args.contact_wait_us * 1_000;
    // The joint state of the newest cycle still waiting for its contact force.
    let mut pending: Option<JointState> = None;
    let mut last_stale_runs = 0;
    let mut wakes = 0u32;
    loop {
        let deadline = pending.map(|js| js.header.t_cycle_ns + wait_ns);
        let wake = stage.wait(deadline)?;
        let started = stage.begin_cycle();
        // Who speaks for the ethercat and filter stages (a restart changes it).
        runner.trust.refresh()?;
        // The active goal is sent on change only: hand it to late subscribers (a live view, a
        // bridge) now and then, since iceoryx2 delivers the history only inside a send.
        wakes = wakes.wrapping_add(1);
        if wakes.is_multiple_of(128) {
            runner.active_goal.update_connections()?;
        }
        match wake {
            Wake::Terminate(sig) => {
                tracing::info!(sig, "terminating");
                break;
            }
            Wake::Ready(_) => {
                // Every wake (an event or the heartbeat tick) drains both listeners and looks at
                // the inputs: a lost event wake-up (iceoryx2 0.10, ipc/tests/lost_wakeup.rs)
                // costs one heartbeat period at most.
                cycle.try_wait(|_| {})?;
                contact_event.try_wait(|_| {})?;
                {
                    if let Some(js) = joint_state.latest_trusted(&runner.trust)? {
                        if let Some(old) = pending.take() {
                            // A new cycle before the old one's contact: step the old one stale.
                            runner.step(&old, None)?;
                        }
                        pending = Some(js);
                    }
                }
                if let Some(cf) = contact.latest_trusted(&runner.trust)? {
                    let js = match pending {
                        Some(js) if js.header.cycle == cf.header.cycle => Some(js),
                        _ => joint_state
                            .latest_trusted(&runner.trust)?
                            .filter(|js| js.header.cycle == cf.header.cycle),
                    };
                    if let Some(js) = js {
                        runner.step(&js, Some(&cf))?;
                        pending = None;
                        stage.end_cycle(started, js.header.cycle, false);
                    }
                }
            }
            Wake::Deadline => {
                if let Some(js) = pending.take() {
                    runner.step(&js, None)?;
                    stage.end_cycle(started, js.header.cycle, true);
                }
            }
        }
        while let Some(g) = goals.next()? {
            runner.offer(&g)?;
        }
        let degraded = runner.stale_runs != last_stale_runs;
        last_stale_runs = runner.stale_runs;
        if runner.last_cycle.is_some() {
            stage.set_state(if degraded {
                StageState::Degraded
            } else {
                StageState::Running
            });
        }
    }
    stage.shutdown();
    Ok(())
}
