//! The planner stage's ports: iceoryx2 subscribers -> [`PlannerInputs`], [`PlannerOutputs`] ->
//! publishers, and the wake handling of the binary (which joint state to step with which
//! contact force, and when to give up waiting for it). The logic is [`PlannerStage`]'s.
//!
//! Woken by the cycle event: it steps with the joint state of cycle k and the newest contact
//! force the filter has published. The filter is woken by the same event and computes in
//! parallel (on the other CPU, or after the planner on the same one: `config/launch/target.toml`
//! gives it the lower priority); the planner never waits for it, so the filter's wake-up is
//! not on the path tick -> command (issue 20). How old the force is stays visible:
//! `PlannerStatus.contact_cycle` (the force's cycle, usually k-1) and `contact_age_ns` (its
//! tactile sample's age); [`PlannerStage`] takes one more than `[contact]
//! max_force_lag_cycles` behind as stale.
//!
//! Reads are trusted ([`Trust`]: samples only from the producer stage's instance per
//! `supervisor/roster`). `PlannerStatus.compute_ns` is measured here, around the step.
//!
//! In lockstep ([`touchplan_runtime::lockstep`]) cycle k steps with the newest force of a cycle
//! before k (on a fast filter the force of k itself came already: it waits for step k+1), goals
//! are taken after a step only, and the cycle is acknowledged after the goals: the same inputs
//! at the same step on any host.

use crate::active_goal::Offer;
use crate::stage::{PlannerInputs, PlannerOutputs, PlannerStage};
use touchplan_ipc::iceoryx2::port::listener::Listener;
use touchplan_ipc::trust::Trust;
use touchplan_ipc::{
    ActiveGoal, ContactForce, IoxNode, JointCommand, JointState, Namespace, PlannerStatus,
    Publisher, Service, StageState, Subscriber, TaskGoal, drain, monotonic_ns, topics,
};
use touchplan_runtime::cycle::{CycleStep, CycleTime};
use touchplan_runtime::lockstep::Acker;
use touchplan_runtime::{Stage, StageError, Wake};

/// The planner's publishers (opened after the standby: a warm standby sends nothing).
struct Outputs {
    commands: Publisher<JointCommand>,
    status: Publisher<PlannerStatus>,
    active_goal: Publisher<ActiveGoal>,
    // lockstep: the acknowledgement of each cycle's outputs
    acker: Option<Acker>,
}

/// Subscribers, listeners and (after [`PlannerPorts::open_outputs`]) publishers.
pub struct PlannerPorts {
    joint_state: Subscriber<JointState>,
    contact: Subscriber<ContactForce>,
    goals: Subscriber<TaskGoal>,
    kept: Subscriber<ActiveGoal>,
    trust: Trust,
    cycle: Listener<Service>,
    outputs: Option<Outputs>,
    /// The newest contact force (kept across cycles: the filter publishes one per cycle, which
    /// the planner may read before or after its step).
    newest_contact: Option<ContactForce>,
    /// Lockstep: a force of the cycle being stepped (the filter was faster), kept for the next
    /// step, so that cycle k steps with the force of k-1 on any host.
    pending_contact: Option<ContactForce>,
    inputs: PlannerInputs,
    out: PlannerOutputs,
    last_stale_steps: u64,
    wakes: u32,
}

impl PlannerPorts {
    /// The subscriptions (before the standby).
    pub fn open(node: &IoxNode, ns: &Namespace) -> Result<Self, StageError> {
        Ok(Self {
            joint_state: topics::JOINT_STATE.subscriber(node, ns, 1)?,
            contact: topics::CONTACT_FORCE.subscriber(node, ns, 4)?,
            goals: topics::TASK_GOAL.subscriber(node, ns, 8)?,
            kept: topics::KEPT_GOAL.subscriber(node, ns, 4)?,
            trust: Trust::open(node, ns)?,
            cycle: topics::CYCLE.listener(node, ns)?,
            outputs: None,
            newest_contact: None,
            pending_contact: None,
            inputs: PlannerInputs::default(),
            out: PlannerOutputs::default(),
            last_stale_steps: 0,
            wakes: 0,
        })
    }

    /// The publishers, once promoted (`stage.standby()` returned true), and the cycle
    /// listener attached to the stage's waiter.
    pub fn open_outputs(&mut self, stage: &mut Stage, ns: &Namespace) -> Result<(), StageError> {
        let node = stage.node();
        self.outputs = Some(Outputs {
            commands: topics::JOINT_COMMAND.publisher(node, ns)?,
            status: topics::PLANNER_STATUS.publisher(node, ns)?,
            active_goal: topics::ACTIVE_GOAL.publisher(node, ns)?,
            acker: match touchplan_ipc::time::is_lockstep() {
                true => Some(Acker::open(node, ns, stage.name())?),
                false => None,
            },
        });
        stage.attach(&self.cycle)?;
        Ok(())
    }

    /// Handles one wake: steps the cycles that are due, offers the goals that came, sets the
    /// stage's state. `false`: terminate.
    pub fn on_wake(
        &mut self,
        wake: Wake,
        stage: &mut Stage,
        planner: &mut PlannerStage,
    ) -> Result<bool, StageError> {
        let started = stage.begin_cycle();
        let lockstep = touchplan_ipc::time::is_lockstep();
        let mut stepped = None;
        // Who speaks for the ethercat and filter stages (a restart changes it).
        self.trust.refresh()?;
        // The active goal is sent on change only: hand it to late subscribers (a live view, a
        // bridge) now and then, since iceoryx2 delivers the history only inside a send.
        self.wakes = self.wakes.wrapping_add(1);
        if self.wakes.is_multiple_of(128)
            && let Some(o) = &self.outputs
        {
            o.active_goal.update_connections()?;
        }
        match wake {
            Wake::Terminate(sig) => {
                tracing::info!(sig, "terminating");
                return Ok(false);
            }
            Wake::Ready(_) | Wake::Deadline => {
                // Every wake (the event or the heartbeat tick) drains the listener and looks at
                // the inputs: a lost event wake-up (iceoryx2 0.10, runtime/tests/lost_wakeup.rs)
                // costs one heartbeat period at most.
                drain(&self.cycle)?;
                if !lockstep && let Some(cf) = self.contact.latest_trusted(&self.trust)? {
                    self.newest_contact = Some(cf);
                }
                if let Some(js) = self.joint_state.latest_trusted(&self.trust)? {
                    if lockstep {
                        self.contacts_before(js.header.cycle)?;
                    }
                    let contact = self.newest_contact;
                    self.step(planner, &js, contact.as_ref())?;
                    // a step without a fresh force missed its input
                    stage.end_cycle(started, js.header.cycle, self.out.stale);
                    stepped = Some(js.header.cycle);
                }
            }
        }
        // In lockstep goals are taken after a step only (a goal sent in cycle k's done phase is
        // offered after step k+1 on any host), and the cycle is acknowledged after them.
        if !lockstep || stepped.is_some() {
            while let Some(g) = self.goals.next()? {
                self.offer(planner, &g)?;
            }
        }
        if let (Some(cycle), Some(o)) = (stepped, &mut self.outputs)
            && let Some(a) = &mut o.acker
        {
            a.ack(cycle, touchplan_ipc::ClockTick::CYCLE)?;
        }
        let degraded = planner.stale_steps() != self.last_stale_steps;
        self.last_stale_steps = planner.stale_steps();
        if planner.started() {
            stage.set_state(if degraded {
                StageState::Degraded
            } else {
                StageState::Running
            });
        }
        Ok(true)
    }

    /// Lockstep: the newest contact force of a cycle before `cycle` (one of `cycle` itself
    /// waits in `pending_contact` for the next step).
    fn contacts_before(&mut self, cycle: u64) -> Result<(), StageError> {
        if let Some(p) = self.pending_contact.take_if(|p| p.header.cycle < cycle) {
            self.newest_contact = Some(p);
        }
        while let Some(cf) = self.contact.next_trusted(&self.trust)? {
            if cf.header.cycle < cycle {
                self.newest_contact = Some(cf);
            } else {
                self.pending_contact = Some(cf);
            }
        }
        Ok(())
    }

    /// One step for `js` with its contact force if it came, and the sends.
    fn step(
        &mut self,
        planner: &mut PlannerStage,
        js: &JointState,
        contacts: Option<&ContactForce>,
    ) -> Result<(), StageError> {
        self.inputs.joint_state = *js;
        self.inputs.contacts = contacts.copied();
        // The goal an earlier instance followed (from the supervisor), taken at the first real
        // step (read only then: the read takes it).
        self.inputs.kept = if planner.started() || js.flags & JointState::INPUTS_STALE != 0 {
            None
        } else {
            self.kept.latest_trusted(&self.trust)?
        };
        // the stage clock (stamps): the host's, or in lockstep the joint state's tick
        touchplan_ipc::time::advance_to(js.header.t_cycle_ns);
        let t0 = monotonic_ns();
        planner.step(
            CycleTime::new(js.header.cycle, js.header.t_cycle_ns),
            &self.inputs,
            &mut self.out,
        );
        if let Some(r) = &self.out.resume_refused {
            tracing::warn!(
                goal = r.goal_id,
                "cannot resume the kept goal: {}",
                r.reason
            );
        }
        let Some(o) = &mut self.outputs else {
            return Ok(());
        };
        if let Some(cmd) = self.out.command {
            o.commands.send(cmd)?;
        }
        if let Some(mut s) = self.out.status {
            // a measurement of the host: not part of a lockstep run (0 there)
            s.compute_ns = match touchplan_ipc::time::is_lockstep() {
                true => 0,
                false => monotonic_ns().saturating_sub(t0),
            };
            o.status.send(s)?;
        }
        if let Some(g) = self.out.active_goal {
            o.active_goal.send(g)?;
        }
        Ok(())
    }

    /// A goal from `planner/goal`: accepted, refused (with the code in the status), or
    /// handled before; a changed active goal is sent at once.
    fn offer(&mut self, planner: &mut PlannerStage, g: &TaskGoal) -> Result<(), StageError> {
        match planner.offer(g) {
            Offer::AlreadyHandled => {}
            Offer::Accepted(n) => tracing::info!(goal = g.goal_id, waypoints = n, "new goal"),
            Offer::Refused(code, why) => {
                // A flood of bad goals must not become a log line per cycle: the first, then
                // every power of two.
                let refused = planner.goals().refused_goals();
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
        if let Some(change) = planner.take_goal_change()
            && let Some(o) = &mut self.outputs
        {
            o.active_goal.send(change)?;
        }
        Ok(())
    }
}
