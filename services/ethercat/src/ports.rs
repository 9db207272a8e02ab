//! The ethercat stage's ports: the cycle timer, the bus backend, the subscriptions (joint
//! commands, power commands) and the publications (`JointState` k, then the cycle event),
//! around [`EthercatStage`]'s two halves. The logic is the stage's; this module wires it and
//! says in words, once per episode, what changed.
//!
//! Until the bus is up the first time the stage is Starting and publishes nothing (the backend
//! brings the bus up within each tick's time budget); Ready follows.
//!
//! Reads are trusted ([`Trust`]): only the supervisor's instance commands power, only the
//! planner's instance commands the joints (others are counted as forged and skipped).

use crate::backend::{Backend, BackendError};
use crate::clock::SteeredTimer;
use crate::stage::{BusReading, EthercatOutputs, EthercatStage};
use touchplan_drive::AxisOutputs;
use touchplan_ipc::iceoryx2::port::notifier::Notifier;
use touchplan_ipc::trust::Trust;
use touchplan_ipc::{
    JointCommand, JointState, MAX_JOINTS, Namespace, PortError, PowerCommand, Publisher, Service,
    ServiceError, StageState, Subscriber, topics,
};
use touchplan_runtime::cycle::{CycleStep, CycleTime};
use touchplan_runtime::episodes::{MissLog, StateLog};
use touchplan_runtime::{Stage, StageError, Token, Wake};

/// Errors of the stage's ports.
#[derive(Debug, thiserror::Error)]
pub enum PortsError {
    /// The stage helper failed (wait, heartbeat, state).
    #[error(transparent)]
    Stage(#[from] StageError),
    /// A service could not be opened.
    #[error(transparent)]
    Service(#[from] ServiceError),
    /// A send or receive failed.
    #[error(transparent)]
    Port(#[from] PortError),
    /// The bus backend failed (not a missed exchange: a broken backend).
    #[error("bus exchange: {0}")]
    Backend(#[from] BackendError),
    /// The cycle timer failed.
    #[error("cycle timer: {0}")]
    Timer(#[from] std::io::Error),
    /// The cycle event could not be notified.
    #[error("notifying the cycle event: {0}")]
    Notify(String),
}

/// Timer, backend, subscribers and publishers of the ethercat stage.
pub struct EthercatPorts {
    backend: Box<dyn Backend>,
    timer: SteeredTimer,
    token: Token,
    joint_state: Publisher<JointState>,
    cycle_event: Notifier<Service>,
    commands: Subscriber<JointCommand>,
    power: Subscriber<PowerCommand>,
    trust: Trust,
    outputs: [AxisOutputs; MAX_JOINTS],
    reading: BusReading,
    out: EthercatOutputs,
    started: bool,
    last_state: StageState,
    last_logged_fault: u64,
    // State changes and deadline misses in words, once per episode (a busy host must not flood
    // the log with a line per change).
    state_log: StateLog,
    miss_log: MissLog,
}

impl EthercatPorts {
    /// Opens the ports on `stage`'s node with a cycle timer of `period_ns` attached to its
    /// waiter, around `backend`.
    pub fn open(
        stage: &mut Stage,
        ns: &Namespace,
        backend: Box<dyn Backend>,
        period_ns: u64,
    ) -> Result<Self, PortsError> {
        let node = stage.node();
        let (joint_state, cycle_event) = (
            topics::JOINT_STATE.publisher(node, ns)?,
            topics::CYCLE.notifier(node, ns)?,
        );
        let (commands, power) = (
            topics::JOINT_COMMAND.subscriber(node, ns, 4)?,
            topics::POWER_COMMAND.subscriber(node, ns, 16)?,
        );
        let trust = Trust::open(node, ns)?;
        let timer = SteeredTimer::new(period_ns)?;
        let token = stage.attach_fd(timer.fd())?;
        Ok(Self {
            backend,
            timer,
            token,
            joint_state,
            cycle_event,
            commands,
            power,
            trust,
            outputs: [AxisOutputs::default(); MAX_JOINTS],
            reading: BusReading::default(),
            out: EthercatOutputs::default(),
            started: false,
            last_state: StageState::Starting,
            last_logged_fault: 0,
            state_log: StateLog::new(),
            miss_log: MissLog::new(),
        })
    }

    /// The backend's name, for logs.
    pub fn backend_name(&self) -> &'static str {
        self.backend.name()
    }

    /// Handles one wake: at a tick, one cycle (see the module docs). `false`: terminate.
    pub fn on_wake(
        &mut self,
        wake: Wake,
        stage: &mut Stage,
        ecat: &mut EthercatStage,
    ) -> Result<bool, PortsError> {
        let r = match wake {
            Wake::Terminate(sig) => {
                tracing::info!(sig, "terminating");
                return Ok(false);
            }
            Wake::Ready(r) => r,
            Wake::Deadline => return Ok(true),
        };
        if !r.contains(self.token) {
            return Ok(true);
        }
        let Some(tick) = self.timer.try_tick()? else {
            return Ok(true);
        };
        let started_at = stage.begin_cycle();
        // Cycle numbers start at 1 (0 means "no cycle" in JointState::cmd_cycle).
        let now = CycleTime::new(tick.index + 1, tick.scheduled_ns);
        let n = ecat.len();
        if !self.started {
            // The bus is brought up within the tick's budget; nothing is published.
            self.outputs = [AxisOutputs::default(); MAX_JOINTS];
            self.exchange(now, n)?;
            stage.set_error_code(self.backend.error_code());
            self.timer.steer(self.backend.take_tick_correction_ns())?;
            if self.backend.bus_up() {
                self.started = true;
                stage.ready()?;
                self.last_state = StageState::Ready;
                tracing::info!(cycle = now.cycle, "ethercat stage ready");
            }
            stage.end_cycle(started_at, now.cycle, false);
            return Ok(true);
        }
        if tick.missed > 0 {
            stage.add_deadline_misses(tick.missed);
        }
        self.trust.refresh()?;
        self.power.for_each_trusted(&self.trust, |p| {
            if ecat.power_command(p) {
                tracing::info!(
                    cycle = now.cycle,
                    "power commanded on after the bus loss: drives may enable"
                );
            }
        })?;
        let cmd = self.commands.latest_trusted(&self.trust)?;
        ecat.prepare(now, cmd.as_ref(), tick.missed, &mut self.outputs);
        self.exchange(now, n)?;
        ecat.step(now, &self.reading, &mut self.out);
        self.joint_state.send(self.out.joint_state)?;
        (self.cycle_event.notify()).map_err(|e| PortsError::Notify(format!("{e:?}")))?;
        self.timer.steer(self.backend.take_tick_correction_ns())?;
        stage.set_error_code(self.out.error_code);
        let ok = self.reading.status.working_counter_ok;
        let cause = if ok {
            "this stage's cycle"
        } else {
            "the bus exchange"
        };
        (self.miss_log).misses(u64::from(self.out.missed), cause, now.t_ns);
        self.state_log.end_if_quiet(now.t_ns);
        let state = self.out.state;
        if state != self.last_state {
            (self.state_log).change(self.last_state, state, self.out.why, now.t_ns);
            if state == StageState::Fault && now.cycle > self.last_logged_fault + 1000 {
                self.last_logged_fault = now.cycle;
                log_drives(ecat);
            }
            stage.set_state(state);
            self.last_state = state;
        }
        stage.end_cycle(started_at, now.cycle, self.out.missed);
        Ok(true)
    }

    /// One exchange of `self.outputs[..n]` into `self.reading`.
    fn exchange(&mut self, now: CycleTime, n: usize) -> Result<(), PortsError> {
        self.reading.status = self.backend.exchange(
            now.cycle,
            now.t_ns,
            &self.outputs[..n],
            &mut self.reading.inputs[..n],
        )?;
        self.reading.backend_code = self.backend.error_code();
        Ok(())
    }

    /// The counters of the bus and the cycle, in the log at the end.
    pub fn finish(&self, stage: &Stage, ecat: &EthercatStage) {
        if let Some(r) = self.backend.report() {
            tracing::info!(counters = %r, "bus");
        }
        let c = ecat.cycle().counters();
        tracing::info!(
            cycles = stage.heartbeat().cycles,
            deadline_misses = c.deadline_misses,
            overruns = c.overruns,
            bus_misses = c.bus_misses,
            bus_lost = c.bus_lost,
            "cycle"
        );
    }
}

/// Every drive's state and error code (at a fault, at most once a second).
fn log_drives(ecat: &EthercatStage) {
    let cycle = ecat.cycle();
    for (i, d) in cycle.inputs().iter().enumerate() {
        tracing::warn!(
            drive = i,
            state = cycle.drive_state(i).as_str(),
            error_code = d.error_code,
            bus_lost = cycle.bus_lost(),
            "drive"
        );
    }
}
