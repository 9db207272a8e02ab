//! The sim stage's ports around a [`SimStage`]: `ethercat/process_data_out` in (with its event),
//! `process_data_in`, the CAN bus, the relay state and the drive guard out; the supervisor's
//! power commands (trusted) and `sim/control` in. One step per exchange request of a wake (the
//! first with the wake's commands), or one without when none came.

use crate::stage::{SimInputs, SimOutputs, SimStage};
use std::time::Duration;
use touchplan_ipc::iceoryx2::port::listener::Listener;
use touchplan_ipc::iceoryx2::port::notifier::Notifier;
use touchplan_ipc::trust::Trust;
use touchplan_ipc::{
    CanFrame, DriveGuard, Namespace, PowerCommand, ProcessDataIn, ProcessDataOut, Publisher,
    RelayState, Service, SimControl, Subscriber, drain, monotonic_ns, notify, topics,
};
use touchplan_runtime::cycle::{CycleStep, CycleTime};
use touchplan_runtime::{PeriodicTimer, Stage, StageError, Token, Wake};

/// The sim stage's ports.
pub struct SimPorts {
    pd_out: Subscriber<ProcessDataOut>,
    pd_out_event: Listener<Service>,
    pd_in: Publisher<ProcessDataIn>,
    pd_in_event: Notifier<Service>,
    can: Publisher<CanFrame>,
    can_event: Notifier<Service>,
    power: Subscriber<PowerCommand>,
    relay: Publisher<RelayState>,
    control: Subscriber<SimControl>,
    trust: Trust,
    guard: Publisher<DriveGuard>,
    timer: PeriodicTimer,
    timer_token: Token,
    inputs: SimInputs,
    out: SimOutputs,
}

impl SimPorts {
    /// Every port, attached to the stage's waiter (the sim has no standby).
    pub fn open(stage: &mut Stage, ns: &Namespace) -> Result<Self, StageError> {
        let pd_out_event = topics::PROCESS_DATA_OUT_EVENT.listener(stage.node(), ns)?;
        let timer = PeriodicTimer::new(Duration::from_millis(1))?;
        stage.attach(&pd_out_event)?;
        let timer_token = stage.attach(&timer)?;
        let node = stage.node();
        Ok(Self {
            pd_out: topics::PROCESS_DATA_OUT.subscriber(node, ns, 2)?,
            pd_in: topics::PROCESS_DATA_IN.publisher(node, ns)?,
            pd_in_event: topics::PROCESS_DATA_IN_EVENT.notifier(node, ns)?,
            can: topics::CAN_BUS.publisher(node, ns)?,
            can_event: topics::CAN_BUS_EVENT.notifier(node, ns)?,
            power: topics::POWER_COMMAND.subscriber(node, ns, 16)?,
            relay: topics::RELAY_STATE.publisher(node, ns)?,
            control: topics::SIM_CONTROL.subscriber(node, ns, 32)?,
            trust: Trust::open(node, ns)?,
            guard: topics::DRIVE_GUARD.publisher(node, ns)?,
            pd_out_event,
            timer_token,
            timer,
            inputs: SimInputs::default(),
            out: SimOutputs::default(),
        })
    }

    /// Sends the relay's state (once before Ready).
    pub fn send_relay(&mut self, state: RelayState) -> Result<(), StageError> {
        Ok(self.relay.send(state)?)
    }

    /// Handles one wake. `false`: terminate.
    pub fn on_wake(
        &mut self,
        wake: Wake,
        stage: &mut Stage,
        sim: &mut SimStage,
    ) -> Result<bool, StageError> {
        let r = match wake {
            Wake::Terminate(sig) => {
                tracing::info!(sig, "terminating");
                return Ok(false);
            }
            Wake::Ready(r) => r,
            Wake::Deadline => return Ok(true),
        };
        let timer = r.contains(self.timer_token);
        // The relay listens to the supervisor's instance only: a forged energize (a process of
        // the same user filling in power/command after the supervisor died) keeps nothing on.
        self.trust.refresh()?;
        self.inputs.clear_commands();
        let inputs = &mut self.inputs;
        self.power
            .for_each_trusted(&self.trust, |cmd| inputs.push_power(cmd))?;
        self.control.for_each(|c| inputs.push_control(c))?;
        // At every wake (its 1 ms timer included), not only on the event: a lost event wake-up
        // (iceoryx2 0.10, runtime/tests/lost_wakeup.rs) would leave the ethercat stage unanswered.
        drain(&self.pd_out_event)?;
        let mut stepped = false;
        loop {
            let exchange = self.pd_out.next()?;
            if exchange.is_none() && stepped {
                break;
            }
            let started = stage.begin_cycle();
            self.inputs.exchange = exchange;
            // the idle check once a wake, after its exchanges
            self.inputs.timer = timer && exchange.is_none();
            // The step's time: the exchange's tick in lockstep (its virtual time, which the
            // stamps of this step's answer and frames carry), the host's in real time; the
            // relay's dead-man always on the host's clock.
            let wall = monotonic_ns();
            let now = match exchange {
                Some(x) if touchplan_ipc::time::is_lockstep() => {
                    touchplan_ipc::time::advance_to(x.header.t_cycle_ns)
                }
                _ if touchplan_ipc::time::is_lockstep() => touchplan_ipc::time::now_ns(),
                _ => wall,
            };
            self.inputs.relay_ns = wall;
            sim.step(
                CycleTime::new(exchange.map_or(0, |x| x.header.cycle), now),
                &self.inputs,
                &mut self.out,
            );
            self.inputs.clear_commands();
            stepped = true;
            self.send(stage)?;
            if let Some(x) = exchange {
                stage.end_cycle(started, x.header.cycle, false);
            } else {
                break;
            }
        }
        if timer {
            self.timer.try_tick()?;
        }
        Ok(true)
    }

    /// The step's CAN frames, then their event.
    fn send_frames(&mut self) -> Result<(), StageError> {
        for f in self.out.frames.frames() {
            self.can.send(*f)?;
        }
        if !self.out.frames.is_empty() {
            notify(&self.can_event)?;
        }
        Ok(())
    }

    /// The end: what the drive guard saw and the refused controls, logged.
    pub fn finish(sim: &SimStage) {
        let g = sim.sim().guard();
        if g.violations() > 0 {
            tracing::error!(
                over_velocity = g.over_velocity,
                outside_range = g.outside_range,
                position_jumps = g.position_jumps,
                "drive guard: invalid drive outputs were sent"
            );
        }
        if sim.bad_controls() > 0 {
            tracing::warn!(
                bad_controls = sim.bad_controls(),
                "SimControl commands refused"
            );
        }
    }

    /// The sends and logs of one step.
    fn send(&mut self, stage: &mut Stage) -> Result<(), StageError> {
        // In real time the answer goes first (the ethercat stage waits for it). In lockstep the
        // step's frames go first: the answer makes the cycle master announce the bus phase,
        // and the bus readers must find every frame of the cycle then.
        let frames_first = touchplan_ipc::time::is_lockstep();
        if frames_first {
            self.send_frames()?;
        }
        let out = &self.out;
        if let Some(answer) = out.answer {
            self.pd_in.send(answer)?;
            notify(&self.pd_in_event)?;
        }
        if let Some(g) = out.guard {
            self.guard.send(g)?;
        }
        if !frames_first {
            self.send_frames()?;
        }
        let out = &self.out;
        match out.state {
            Some(s @ touchplan_ipc::StageState::Running) => {
                stage.set_state(s);
                tracing::info!("exchanges arriving: running");
            }
            Some(s) => {
                stage.set_state(s);
                tracing::info!("no exchange for 100 ms: ready");
            }
            None => {}
        }
        if let Some(s) = out.relay {
            if out.relay_changed {
                let reason = touchplan_ipc::names::RELAY_REASON
                    .name_of(i64::from(s.reason))
                    .unwrap_or("unknown");
                if s.energized != 0 {
                    tracing::info!("relay energized");
                } else {
                    tracing::info!(reason, "relay off");
                }
            }
            self.relay.send(s)?;
        }
        Ok(())
    }
}
