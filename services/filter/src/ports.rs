//! The filter stage's ports: the trusted joint state and tactile samples in, the
//! `ContactForce` of cycle k out, then the planner notified; around a [`ContactStage`].
//!
//! Woken by the cycle event of the ethercat stage; at every wake (the event, or the heartbeat
//! tick) the listener is drained and the newest joint state looked at: a lost event wake-up
//! (iceoryx2 0.10, runtime/tests/lost_wakeup.rs) delays a cycle by one heartbeat period, never
//! stalls the stage.

use crate::stage::{ContactStage, FilterInputs, FilterOutputs};
use touchplan_ipc::iceoryx2::port::listener::Listener;
use touchplan_ipc::iceoryx2::port::notifier::Notifier;
use touchplan_ipc::trust::Trust;
use touchplan_ipc::{
    ContactForce, JointState, Namespace, Publisher, Service, StageState, Subscriber, TactileSample,
    drain, notify, topics,
};
use touchplan_runtime::cycle::{CycleStep, CycleTime};
use touchplan_runtime::lockstep::Acker;
use touchplan_runtime::{Stage, StageError, Wake};

/// The publisher and the planner's event (opened after the standby).
struct Outputs {
    contact_force: Publisher<ContactForce>,
    ready: Notifier<Service>,
    // lockstep: the acknowledgement of each cycle's contact force
    acker: Option<Acker>,
}

/// The filter stage's ports.
pub struct FilterPorts {
    tactile: Subscriber<TactileSample>,
    joints: Subscriber<JointState>,
    trust: Trust,
    cycle: Listener<Service>,
    outputs: Option<Outputs>,
    inputs: FilterInputs,
    out: FilterOutputs,
    degraded: bool,
}

impl FilterPorts {
    /// The subscriptions (before the standby).
    pub fn open(stage: &Stage, ns: &Namespace) -> Result<Self, StageError> {
        let node = stage.node();
        Ok(Self {
            tactile: topics::TACTILE.subscriber(node, ns, 16)?,
            joints: topics::JOINT_STATE.subscriber(node, ns, 1)?,
            trust: Trust::open(node, ns)?,
            cycle: topics::CYCLE.listener(node, ns)?,
            outputs: None,
            inputs: FilterInputs::default(),
            out: FilterOutputs::default(),
            degraded: false,
        })
    }

    /// The publisher and notifier, once promoted (`stage.standby()` returned true); the cycle
    /// event attached to the stage's waiter.
    pub fn open_outputs(&mut self, stage: &mut Stage, ns: &Namespace) -> Result<(), StageError> {
        let node = stage.node();
        self.outputs = Some(Outputs {
            contact_force: topics::CONTACT_FORCE.publisher(node, ns)?,
            ready: topics::CONTACT_FORCE_EVENT.notifier(node, ns)?,
            acker: match touchplan_ipc::time::is_lockstep() {
                true => Some(Acker::open(node, ns, stage.name())?),
                false => None,
            },
        });
        stage.attach(&self.cycle)?;
        Ok(())
    }

    /// Handles one wake. `false`: terminate.
    pub fn on_wake(
        &mut self,
        wake: Wake,
        stage: &mut Stage,
        filter: &mut ContactStage,
    ) -> Result<bool, StageError> {
        match wake {
            Wake::Terminate(sig) => {
                tracing::info!(sig, "terminating");
                return Ok(false);
            }
            Wake::Ready(_) => {}
            Wake::Deadline => return Ok(true),
        }
        drain(&self.cycle)?;
        let started = stage.begin_cycle();
        self.trust.refresh()?;
        let Some(js) = self.joints.latest_trusted(&self.trust)? else {
            return Ok(true);
        };
        self.inputs.joint_state = js;
        self.inputs.samples = [None; touchplan_ipc::MAX_CONTACTS];
        let inputs = &mut self.inputs;
        self.tactile
            .for_each_trusted(&self.trust, |s| inputs.put(s))?;
        // the stage clock: the host's, or in lockstep the joint state's tick
        let now = CycleTime::new(
            js.header.cycle,
            touchplan_ipc::time::advance_to(js.header.t_cycle_ns),
        );
        filter.step(now, &self.inputs, &mut self.out);
        if let Some(o) = &mut self.outputs {
            o.contact_force.send(self.out.contact_force)?;
            notify(&o.ready)?;
            if let Some(a) = &mut o.acker {
                a.ack(js.header.cycle, touchplan_ipc::ClockTick::CYCLE)?;
            }
        }
        stage.end_cycle(started, js.header.cycle, false);
        if self.out.any_stale != self.degraded {
            self.degraded = self.out.any_stale;
            if self.degraded {
                tracing::warn!("tactile data stale: publishing no contact");
            }
        }
        stage.set_state(if self.degraded {
            StageState::Degraded
        } else {
            StageState::Running
        });
        Ok(true)
    }
}
