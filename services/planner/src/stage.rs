//! The planner stage's cycle, without processes: [`PlannerStage`] implements
//! [`CycleStep`]: the joint state of cycle k and the newest contact force (or none: stale) in,
//! the joint command of cycle k, the planner status and a changed active goal out.
//!
//! The binary (`services/planner/src/main.rs`) wires ports to it ([`crate::ports`]); the
//! in-process runs (the lockstep experiment, `tests/tests/band_physics.rs`) call the same
//! [`CycleStep::step`] with values.
//!
//! - A joint state without fresh bus inputs (`INPUTS_STALE`: no drive has answered yet, or this
//!   cycle's exchange failed) is not a measurement: no step, no command (the ethercat stage
//!   counts the miss and holds), and the planner never starts from it.
//! - The first step starts the planner from the measured joint state (no velocity jump when
//!   (re)starting mid-motion) and then resumes the goal an earlier instance followed
//!   ([`PlannerInputs::kept`], read by the runner only while [`PlannerStage::started`] is false).
//! - The contact force is the newest the filter has published: the filter computes it from the
//!   same joint states in parallel, off the critical path (its output is low-pass filtered at
//!   10 Hz, 82 ms of group delay: a cycle of extra age changes nothing the planner can feel), so
//!   it is usually that of cycle k-1 (`PlannerStatus.contact_cycle`; `contact_age_ns` is the age
//!   of the tactile sample behind it). One more than `[contact] max_force_lag_cycles` behind the
//!   joint state, or none, is stale: the step keeps the trajectory, marks every contact stale
//!   (the status says `CONTACT_STALE`) and invents no force.
//! - Goals ([`TaskGoal`]) are offered between steps ([`PlannerStage::offer`]), as they arrive.
//!
//! `PlannerStatus.compute_ns` is left 0: it is the runner's measurement of the host.

use crate::active_goal::{GoalFollower, Offer};
use crate::goal::GoalLimits;
use crate::{ContactState, JointVector, Planner, PlannerConfig, PlannerInput, PlannerOutput};
use nalgebra::Vector3;
use touchplan_ipc::{
    ActiveGoal, Contact, ContactForce, JointCommand, JointState, MAX_CONTACTS, MAX_JOINTS,
    PlannerStatus, TaskGoal,
};
use touchplan_runtime::cycle::{CycleStep, CycleTime};

/// What one planner step reads.
#[derive(Clone, Copy, Debug, Default)]
pub struct PlannerInputs {
    /// The joint state of cycle k.
    pub joint_state: JointState,
    /// The newest contact force (usually of cycle k-1); `None`, or older than
    /// `[contact] max_force_lag_cycles`: a stale step.
    pub contacts: Option<ContactForce>,
    /// The goal an earlier instance followed (the supervisor's `supervisor/active_goal`), taken
    /// at the first step only.
    pub kept: Option<ActiveGoal>,
}

/// The kept goal could not be resumed (at the first step).
#[derive(Clone, Debug, PartialEq)]
pub struct ResumeRefused {
    /// The kept goal's id.
    pub goal_id: u64,
    /// Why.
    pub reason: String,
}

/// What one planner step writes (all `None` when the joint state was no measurement).
#[derive(Clone, Debug, Default)]
pub struct PlannerOutputs {
    /// For `ethercat/command` (velocity mode, `q_cmd` as the position).
    pub command: Option<JointCommand>,
    /// For `planner/status` (`compute_ns` 0: the runner's).
    pub status: Option<PlannerStatus>,
    /// For `planner/active_goal`, when it changed.
    pub active_goal: Option<ActiveGoal>,
    /// The library's whole output (for in-process runs; the ports do not send it).
    pub planner: Option<PlannerOutput>,
    /// The step had no fresh contact force.
    pub stale: bool,
    /// The kept goal was refused at the first step (to log).
    pub resume_refused: Option<ResumeRefused>,
}

/// The planner stage's logic: [`Planner`] + [`GoalFollower`] + the cycle bookkeeping.
pub struct PlannerStage {
    planner: Planner,
    input: PlannerInput,
    goals: GoalFollower,
    last_cycle: Option<u64>,
    stale_steps: u64,
    max_force_lag: u64,
}

/// The joint positions and velocities of a joint state (entries beyond its count zero).
pub fn joints(js: &JointState) -> (JointVector, JointVector) {
    let n = (js.count as usize).min(MAX_JOINTS);
    let mut q = JointVector::zeros();
    let mut qd = JointVector::zeros();
    for i in 0..n {
        q[i] = js.position[i];
        qd[i] = js.velocity[i];
    }
    (q, qd)
}

impl PlannerStage {
    /// The stage for `planner`, goals checked against `limits` and timed with `config`'s
    /// `trajectory.max_accel` (as [`GoalLimits::of`] gives them for the planner's chain).
    pub fn new(planner: Planner, limits: GoalLimits, config: &PlannerConfig) -> Self {
        Self {
            input: planner.input_template(),
            goals: GoalFollower::new(limits, config.trajectory.max_accel),
            planner,
            last_cycle: None,
            stale_steps: 0,
            max_force_lag: config.contact.max_force_lag_cycles,
        }
    }

    /// The planner.
    pub fn planner(&self) -> &Planner {
        &self.planner
    }

    /// The goal follower.
    pub fn goals(&self) -> &GoalFollower {
        &self.goals
    }

    /// A step has run (the planner started from a measured joint state).
    pub fn started(&self) -> bool {
        self.last_cycle.is_some()
    }

    /// The cycle of the newest step.
    pub fn last_cycle(&self) -> Option<u64> {
        self.last_cycle
    }

    /// Steps without a fresh contact force so far.
    pub fn stale_steps(&self) -> u64 {
        self.stale_steps
    }

    /// A goal from `planner/goal`: accepted, refused (the code goes into the next status), or
    /// handled before. The changed active goal is in [`PlannerStage::take_goal_change`].
    pub fn offer(&mut self, g: &TaskGoal) -> Offer {
        self.goals.offer(g, &mut self.planner)
    }

    /// The active goal if it changed since the last call, stamped with the newest step's cycle.
    pub fn take_goal_change(&mut self) -> Option<ActiveGoal> {
        let mut g = self.goals.take_change()?;
        g.header.cycle = self.last_cycle.unwrap_or(0);
        Some(g)
    }

    /// The planner's contact inputs from the cycle's contact force; `true`: stale.
    fn contact_inputs(&mut self, contacts: Option<&ContactForce>) -> (bool, u64) {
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
        (stale, newest_source)
    }

    /// The status sample of a step (`compute_ns` 0).
    fn status(
        &self,
        js: &JointState,
        contacts: Option<&ContactForce>,
        out: &PlannerOutput,
        stale: bool,
        newest_source: u64,
    ) -> PlannerStatus {
        let st = &out.status;
        let mut s = PlannerStatus {
            controller: st.mode as u32,
            active_contacts: u32::from(st.active_contacts),
            task_error: st.task_error,
            w: out.w.into(),
            w_d: out.w_d.into(),
            q_dot_sq: out.q_dot.norm_squared(),
            ..Default::default()
        };
        s.header.cycle = js.header.cycle;
        s.header.t_cycle_ns = js.header.t_cycle_ns;
        if let Some(cf) = contacts {
            s.contact_cycle = cf.header.cycle;
            if newest_source > 0 {
                s.contact_age_ns = js.header.t_cycle_ns.saturating_sub(newest_source);
            }
        }
        self.goals.fill_status(&mut s, &self.planner);
        for (flag, on) in [
            (PlannerStatus::CONTACT_STALE, stale),
            (PlannerStatus::LIMITER_ACTIVE, st.limiter_active),
            (PlannerStatus::TRAJECTORY_DONE, st.trajectory_done),
            (PlannerStatus::TASK_RELAXED, st.task_relaxed),
        ] {
            if on {
                s.flags |= flag;
            }
        }
        for (i, c) in st.contacts.iter().enumerate().take(MAX_CONTACTS) {
            s.k_n[i] = c.k_n;
            s.u_n[i] = c.u_n;
            s.force[i] = c.force;
            s.t_t[i] = c.t_t;
            if let Some(k) = c.stiffness {
                s.stiffness[i] = k;
                s.stiffness_valid |= 1 << i;
            }
        }
        s
    }
}

impl CycleStep for PlannerStage {
    type Inputs = PlannerInputs;
    type Outputs = PlannerOutputs;

    /// One planner step for the joint state of cycle k (`now` is not used: the step's time is
    /// the joint state's cycle; dt from the cycles since the last step, 1 ms each).
    fn step(&mut self, _now: CycleTime, inputs: &PlannerInputs, out: &mut PlannerOutputs) {
        out.command = None;
        out.status = None;
        out.active_goal = None;
        out.planner = None;
        out.stale = false;
        out.resume_refused = None;
        let js = &inputs.joint_state;
        if js.flags & JointState::INPUTS_STALE != 0 {
            return;
        }
        let (q, q_dot) = joints(js);
        let k = js.header.cycle;
        if self.last_cycle.is_none() {
            self.planner.start_from(&q, &q_dot);
            // A goal an earlier instance was following continues from here.
            if let Some(kept) = &inputs.kept
                && let Err(reason) = self.goals.resume(kept, &mut self.planner)
            {
                out.resume_refused = Some(ResumeRefused {
                    goal_id: kept.goal.goal_id,
                    reason,
                });
            }
        }
        self.input.dt = match self.last_cycle {
            Some(prev) if k > prev => (k - prev) as f64 * 1e-3,
            _ => 1e-3,
        };
        self.last_cycle = Some(k);
        self.input.q = q;
        self.input.q_dot = q_dot;
        let contacts = (inputs.contacts.as_ref())
            .filter(|cf| k.saturating_sub(cf.header.cycle) <= self.max_force_lag);
        let (stale, newest_source) = self.contact_inputs(contacts);
        let o = self.planner.step(&self.input);
        self.goals.after_step(&self.planner);
        if stale {
            self.stale_steps += 1;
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
            cmd.velocity[i] = o.q_dot[i];
            cmd.position[i] = o.q_cmd[i];
        }
        out.command = Some(cmd);
        out.status = Some(self.status(js, contacts, &o, stale, newest_source));
        out.active_goal = self.take_goal_change();
        out.planner = Some(o);
        out.stale = stale;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;
    use touchplan_ipc::{GoalRefusal, GoalState};
    use touchplan_kinematics::Chain;

    fn stage() -> PlannerStage {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
        let config = PlannerConfig::load(&dir.join("planner/default.toml")).expect("config");
        let chain = Chain::from_urdf_file(&dir.join("robot/crops9.urdf"), "base_link", "tool0")
            .expect("model");
        let limits = GoalLimits::of(&chain, &config);
        let planner = Planner::new(chain, &config).expect("planner");
        PlannerStage::new(planner, limits, &config)
    }

    fn joint_state(stage: &PlannerStage, k: u64) -> JointState {
        let q = stage.planner().chain().mid_configuration();
        let mut js = JointState {
            count: stage.planner().chain().dof() as u32,
            ..Default::default()
        };
        for i in 0..stage.planner().chain().dof() {
            js.position[i] = q[i];
        }
        js.header.cycle = k;
        js.header.t_cycle_ns = k * 1_000_000;
        js
    }

    fn contact(k: u64, flags: u32, force: [f64; 3], source_t_ns: u64) -> ContactForce {
        let mut cf = ContactForce {
            count: 1,
            ..Default::default()
        };
        cf.header.cycle = k;
        cf.contacts[0].flags = flags;
        cf.contacts[0].force_p = force;
        cf.contacts[0].source_t_ns = source_t_ns;
        cf
    }

    fn now(k: u64) -> CycleTime {
        CycleTime::of_cycle(k, 1_000_000)
    }

    #[test]
    fn a_joint_state_without_bus_inputs_is_no_step() {
        let mut s = stage();
        let mut js = joint_state(&s, 5);
        js.flags = JointState::INPUTS_STALE;
        let mut out = PlannerOutputs {
            stale: true,
            ..Default::default()
        };
        let inputs = PlannerInputs {
            joint_state: js,
            contacts: None,
            kept: None,
        };
        s.step(now(5), &inputs, &mut out);
        assert!(out.command.is_none() && out.status.is_none() && !out.stale);
        assert!(
            !s.started(),
            "never started from a joint state that is no measurement"
        );
    }

    #[test]
    fn holding_still_at_the_measured_pose_with_the_cycle_and_times_of_the_joint_state() {
        let mut s = stage();
        let mut out = PlannerOutputs::default();
        for k in 10..20 {
            let inputs = PlannerInputs {
                joint_state: joint_state(&s, k),
                contacts: Some(contact(
                    k,
                    Contact::VALID,
                    [0.0; 3],
                    k * 1_000_000 - 300_000,
                )),
                kept: None,
            };
            s.step(now(k), &inputs, &mut out);
            let cmd = out.command.expect("a command");
            let st = out.status.expect("a status");
            assert_eq!((cmd.header.cycle, st.header.cycle), (k, k));
            assert_eq!(cmd.header.t_cycle_ns, k * 1_000_000);
            assert_eq!(cmd.count, 9);
            assert_eq!(cmd.mode, JointCommand::VELOCITY);
            // no goal, no force: zero velocity, q_cmd the measured (start) pose
            let q = s.planner().chain().mid_configuration();
            for i in 0..9 {
                assert!(
                    cmd.velocity[i].abs() < 1e-9,
                    "joint {i}: {}",
                    cmd.velocity[i]
                );
                assert!((cmd.position[i] - q[i]).abs() < 1e-9);
            }
            assert_eq!(st.flags & PlannerStatus::CONTACT_STALE, 0);
            assert_eq!(st.contact_cycle, k);
            assert_eq!(
                st.contact_age_ns, 300_000,
                "the cycle's start minus the source's"
            );
            assert_eq!(st.compute_ns, 0, "the runner's measurement");
            assert!(!out.stale);
        }
        assert_eq!(s.last_cycle(), Some(19));
        assert_eq!(s.stale_steps(), 0);
    }

    #[test]
    fn the_newest_contact_force_is_used_until_it_lags_more_than_the_limit() {
        let mut s = stage();
        let mut out = PlannerOutputs::default();
        let lag = s.max_force_lag;
        assert_eq!(lag, 3, "config/planner/default.toml");
        // the filter's force of cycle 9, used at cycles 10 (lag 1, the usual) .. 9 + lag
        let cf = contact(9, Contact::VALID, [0.0, 0.0, 2.0], 8_700_000);
        for k in 10..=9 + lag + 1 {
            let inputs = PlannerInputs {
                joint_state: joint_state(&s, k),
                contacts: Some(cf),
                kept: None,
            };
            s.step(now(k), &inputs, &mut out);
            let st = out.status.expect("a status");
            if k - 9 <= lag {
                assert_eq!(st.flags & PlannerStatus::CONTACT_STALE, 0, "cycle {k}");
                assert_eq!(st.contact_cycle, 9, "the force's own cycle");
                assert_eq!(st.contact_age_ns, k * 1_000_000 - 8_700_000);
                assert!(!out.stale);
            } else {
                assert_ne!(st.flags & PlannerStatus::CONTACT_STALE, 0, "cycle {k}");
                assert_eq!(st.contact_cycle, 0, "no force used");
                assert!(out.stale);
            }
        }
        assert_eq!(s.stale_steps(), 1);
    }

    #[test]
    fn without_the_contact_force_every_contact_is_stale_and_no_force_is_invented() {
        let mut s = stage();
        let mut out = PlannerOutputs::default();
        let inputs = PlannerInputs {
            joint_state: joint_state(&s, 1),
            contacts: None,
            kept: None,
        };
        s.step(now(1), &inputs, &mut out);
        let st = out.status.expect("a status");
        assert!(out.stale);
        assert_ne!(st.flags & PlannerStatus::CONTACT_STALE, 0);
        assert_eq!(st.contact_cycle, 0);
        assert_eq!(st.force[0], 0.0);
        assert_eq!(s.stale_steps(), 1);
        // a STALE contact in the force message counts as stale too
        let inputs = PlannerInputs {
            joint_state: joint_state(&s, 2),
            contacts: Some(contact(2, Contact::STALE, [0.0, 50.0, 0.0], 0)),
            kept: None,
        };
        s.step(now(2), &inputs, &mut out);
        assert!(out.stale);
        assert_eq!(s.stale_steps(), 2);
        assert_eq!(
            out.status.expect("status").force[0],
            0.0,
            "a stale force is not used"
        );
    }

    #[test]
    fn a_goal_offered_moves_the_tip_and_its_change_is_published_once() {
        let mut s = stage();
        let mut out = PlannerOutputs::default();
        let start = |s: &PlannerStage, k| PlannerInputs {
            joint_state: joint_state(s, k),
            contacts: Some(contact(k, Contact::VALID, [0.0; 3], 0)),
            kept: None,
        };
        s.step(now(1), &start(&s, 1), &mut out);
        let w0 = out.planner.expect("output").w;
        let target = w0 + Vector3::new(0.0, 0.0, -0.02);
        let mut g = TaskGoal {
            goal_id: 7,
            count: 1,
            ..Default::default()
        };
        g.waypoints[0] = target.into();
        g.header.t_produced_ns = 5;
        assert!(matches!(s.offer(&g), Offer::Accepted(1)));
        let change = s.take_goal_change().expect("accepted: a change");
        assert_eq!(change.goal.goal_id, 7);
        assert_eq!(change.header.cycle, 1);
        assert!(s.take_goal_change().is_none(), "once");
        assert!(matches!(s.offer(&g), Offer::AlreadyHandled));
        let mut moved = 0.0f64;
        for k in 2..400 {
            s.step(now(k), &start(&s, k), &mut out);
            let cmd = out.command.expect("command");
            moved = moved.max(cmd.velocity.iter().map(|v| v.abs()).fold(0.0, f64::max));
        }
        assert!(moved > 1e-3, "the goal moves the joints");
        let st = out.status.expect("status");
        assert_eq!(st.goal_id, 7);
        assert_ne!(st.goal_state, GoalState::None as u32);
        // a goal out of reach is refused with its code in the status
        let mut far = g;
        far.goal_id = 8;
        far.waypoints[0] = [10.0, 0.0, 0.0];
        far.header.t_produced_ns = 6;
        assert!(matches!(s.offer(&far), Offer::Refused(_, _)));
        s.step(now(400), &start(&s, 400), &mut out);
        let st = out.status.expect("status");
        assert_eq!(st.refused_goal_id, 8);
        assert_ne!(st.refusal, GoalRefusal::None as u32);
    }

    #[test]
    fn the_kept_goal_is_resumed_at_the_first_step_only() {
        let mut s = stage();
        let mut out = PlannerOutputs::default();
        let js = joint_state(&s, 1);
        // a kept goal that cannot be followed (out of reach) is reported, once
        let mut kept = ActiveGoal {
            state: GoalState::Active as u32,
            ..Default::default()
        };
        kept.goal.goal_id = 3;
        kept.goal.count = 1;
        kept.goal.waypoints[0] = [10.0, 0.0, 0.0];
        let inputs = PlannerInputs {
            joint_state: js,
            contacts: None,
            kept: Some(kept),
        };
        s.step(now(1), &inputs, &mut out);
        let refused = out.resume_refused.clone().expect("refused");
        assert_eq!(refused.goal_id, 3);
        assert!(!refused.reason.is_empty());
        let mut js2 = js;
        js2.header.cycle = 2;
        let inputs = PlannerInputs {
            joint_state: js2,
            contacts: None,
            kept: Some(kept),
        };
        s.step(now(2), &inputs, &mut out);
        assert!(out.resume_refused.is_none(), "only at the first step");
    }
}
