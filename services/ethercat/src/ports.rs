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
    Heartbeat, JointCommand, JointState, MAX_JOINTS, Namespace, PortError, PowerCommand, Publisher,
    Service, ServiceError, StageState, Subscriber, topics,
};
use touchplan_runtime::cycle::{CycleStep, CycleTime};
use touchplan_runtime::episodes::{MissLog, StateLog};
use touchplan_runtime::lockstep::{LockstepConfig, LockstepError, Master, PhaseWait};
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
    /// The lockstep clock's ports failed.
    #[error("lockstep clock: {0}")]
    Lockstep(#[from] LockstepError),
}

/// The cycle master in lockstep ([`touchplan_runtime::lockstep`]): the phase being waited for.
struct Lockstep {
    master: Master,
    period_ns: u64,
    // the cycle of the pending phase (0: the observers' start) and the phase
    cycle: u64,
    phase: u32,
    // the next cycle the start-up ticks use (until the bus is up)
    next_cycle: u64,
    // timed-out phase waits, for the log's rate limit
    timeouts: u64,
    // a phase wait timed out since the last joint state (JointState::LOCKSTEP_LATE)
    late: bool,
    // until the first tick: the supervisor's heartbeats (None: not supervised, or Running seen)
    supervisor: Option<Subscriber<Heartbeat>>,
}

impl Lockstep {
    /// Tick k's virtual time.
    fn time_of(&self, cycle: u64) -> u64 {
        touchplan_ipc::time::LOCKSTEP_EPOCH_NS + cycle * self.period_ns
    }

    /// The start tick (the done phase of the start-up's last cycle): the observers start the
    /// run, no bound on their first acknowledgement.
    fn start(&mut self) -> Result<(), LockstepError> {
        let c = self.cycle;
        let (t, period) = (self.time_of(c), self.period_ns);
        (self.master).tick(c, t, period, touchplan_ipc::ClockTick::DONE)?;
        self.master.begin(c, touchplan_ipc::ClockTick::DONE, false);
        Ok(())
    }
}

/// Timer, backend, subscribers and publishers of the ethercat stage.
pub struct EthercatPorts {
    backend: Box<dyn Backend>,
    timer: SteeredTimer,
    timer_period_ns: u64,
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
    lockstep: Option<Lockstep>,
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
        let timer_period_ns = period_ns;
        let token = stage.attach_fd(timer.fd())?;
        Ok(Self {
            backend,
            timer,
            timer_period_ns,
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
            lockstep: None,
        })
    }

    /// The cycle master of a lockstep clock instead of the timer (after the start-up, which
    /// the timer paces): every tick waits for the participants of `cfg` (see
    /// [`touchplan_runtime::lockstep`]). The sim backend only: a real bus runs in real time.
    pub fn use_lockstep(
        &mut self,
        stage: &mut Stage,
        ns: &Namespace,
        cfg: LockstepConfig,
    ) -> Result<(), PortsError> {
        let supervisor = match cfg.supervised {
            true => Some(topics::HEARTBEAT.subscriber(stage.node(), ns, 256)?),
            false => None,
        };
        let master = Master::open(stage.node(), ns, cfg)?;
        // wakes the stage's wait (any wake polls the acknowledgements: no token needed)
        stage.attach(master.listener())?;
        self.lockstep = Some(Lockstep {
            master,
            period_ns: self.timer_period_ns,
            cycle: 0,
            phase: 0,
            next_cycle: 1,
            timeouts: 0,
            late: false,
            supervisor,
        });
        Ok(())
    }

    /// The deadline of the stage's next wait (a lockstep phase's bound), if any.
    pub fn deadline(&self) -> Option<u64> {
        self.lockstep.as_ref().and_then(|l| l.master.deadline())
    }

    /// The backend's name, for logs.
    pub fn backend_name(&self) -> &'static str {
        self.backend.name()
    }

    /// Handles one wake: at a tick, one cycle (see the module docs); in lockstep, the phases
    /// the acknowledgements complete. `false`: terminate.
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
            Wake::Ready(r) => Some(r),
            Wake::Deadline => None,
        };
        if self.started && self.lockstep.is_some() {
            self.lockstep_advance(stage, ecat)?;
            return Ok(true);
        }
        if !r.is_some_and(|r| r.contains(self.token)) {
            return Ok(true);
        }
        let Some(tick) = self.timer.try_tick()? else {
            return Ok(true);
        };
        let started_at = stage.begin_cycle();
        // Cycle numbers start at 1 (0 means "no cycle" in JointState::cmd_cycle).
        let mut now = CycleTime::new(tick.index + 1, tick.scheduled_ns);
        if let Some(l) = &mut self.lockstep {
            // the start-up ticks are the timer's, their cycles and times the lockstep clock's
            now = CycleTime::new(l.next_cycle, l.time_of(l.next_cycle));
            l.next_cycle += 1;
            touchplan_ipc::time::advance_to(now.t_ns);
        }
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
                if let Some(l) = &mut self.lockstep {
                    self.timer.disarm()?;
                    l.cycle = now.cycle;
                    l.phase = touchplan_ipc::ClockTick::DONE;
                    let observers = l.master.config().observers.join(", ");
                    tracing::info!(
                        cycle = now.cycle,
                        observers,
                        supervised = l.supervisor.is_some(),
                        "lockstep clock: the run starts when the supervisor reports Running and \
                         every observer has acknowledged this cycle"
                    );
                    if l.supervisor.is_none() {
                        l.start()?;
                    }
                }
            }
            stage.end_cycle(started_at, now.cycle, false);
            return Ok(true);
        }
        if tick.missed > 0 {
            stage.add_deadline_misses(tick.missed);
        }
        self.compute(now, tick.missed, ecat)?;
        self.publish()?;
        self.bookkeeping(now, stage, ecat)?;
        stage.end_cycle(started_at, now.cycle, self.out.missed);
        Ok(true)
    }

    /// Lockstep: completes the phases whose acknowledgements came, issuing the next tick after
    /// the done phase; returns with a phase pending (the stage waits for its acknowledgements or
    /// its bound, [`EthercatPorts::deadline`]).
    fn lockstep_advance(
        &mut self,
        stage: &mut Stage,
        ecat: &mut EthercatStage,
    ) -> Result<(), PortsError> {
        use touchplan_ipc::ClockTick;
        loop {
            let Some(l) = &mut self.lockstep else {
                return Ok(());
            };
            if let Some(beats) = &l.supervisor {
                // the first tick waits for the whole pipeline: the supervisor reports Running
                let mut running = false;
                beats.for_each(|b| {
                    running |= b.stage_name() == "supervisor"
                        && StageState::from_code(b.state) == Some(StageState::Running);
                })?;
                if !running {
                    return Ok(());
                }
                tracing::info!(
                    cycle = l.cycle,
                    "lockstep clock: the supervisor reports Running"
                );
                l.supervisor = None;
                l.start()?;
            }
            match l.master.poll()? {
                PhaseWait::Pending => return Ok(()),
                PhaseWait::Complete => {}
                PhaseWait::TimedOut(mask) => {
                    l.timeouts += 1;
                    l.late = true;
                    if l.timeouts.is_power_of_two() {
                        tracing::error!(
                            cycle = l.cycle,
                            phase = ClockTick::phase_name(l.phase),
                            missing = l.master.missing(mask),
                            wait_ms = l.master.config().wait_ns / 1_000_000,
                            timed_out_phases = l.timeouts,
                            "lockstep: no acknowledgement in time, a fault of the stage named; the \
                             cycle goes on and the run is no longer deterministic (does it speak \
                             the lockstep clock? touchplan_ipc::ClockAck)"
                        );
                    }
                }
            }
            let (cycle, t_ns) = (l.cycle, l.time_of(l.cycle));
            match l.phase {
                ClockTick::BUS => {
                    // the bus readers are done: the joint state is the cycle phase's tick
                    l.phase = ClockTick::CYCLE;
                    l.master.begin(cycle, l.phase, true);
                    if std::mem::take(&mut l.late) {
                        self.out.joint_state.flags |= JointState::LOCKSTEP_LATE;
                    }
                    self.publish()?;
                }
                ClockTick::CYCLE => {
                    l.phase = ClockTick::DONE;
                    l.master.tick(cycle, t_ns, l.period_ns, ClockTick::DONE)?;
                    l.master.begin(cycle, l.phase, true);
                }
                _ => {
                    // tick k+1
                    let cycle = cycle + 1;
                    let now = CycleTime::new(cycle, l.time_of(cycle));
                    touchplan_ipc::time::advance_to(now.t_ns);
                    let started_at = stage.begin_cycle();
                    self.compute(now, 0, ecat)?;
                    self.bookkeeping(now, stage, ecat)?;
                    stage.end_cycle(started_at, now.cycle, self.out.missed);
                    let Some(l) = &mut self.lockstep else {
                        return Ok(());
                    };
                    l.cycle = cycle;
                    l.phase = ClockTick::BUS;
                    l.master
                        .tick(cycle, now.t_ns, l.period_ns, ClockTick::BUS)?;
                    l.master.begin(cycle, l.phase, true);
                }
            }
        }
    }

    /// Cycle k up to its joint state: power commands, the newest joint command, the outputs,
    /// the exchange, the inputs.
    fn compute(
        &mut self,
        now: CycleTime,
        missed_ticks: u64,
        ecat: &mut EthercatStage,
    ) -> Result<(), PortsError> {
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
        ecat.prepare(now, cmd.as_ref(), missed_ticks, &mut self.outputs);
        self.exchange(now, ecat.len())?;
        ecat.step(now, &self.reading, &mut self.out);
        Ok(())
    }

    /// `JointState` k, then the cycle event.
    fn publish(&mut self) -> Result<(), PortsError> {
        self.joint_state.send(self.out.joint_state)?;
        (self.cycle_event.notify()).map_err(|e| PortsError::Notify(format!("{e:?}")))?;
        Ok(())
    }

    /// After the cycle: the timer's steering, the error code, misses and state changes in words.
    fn bookkeeping(
        &mut self,
        now: CycleTime,
        stage: &mut Stage,
        ecat: &EthercatStage,
    ) -> Result<(), PortsError> {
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
        Ok(())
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
        if let Some(l) = &self.lockstep {
            let faults: Vec<String> = (l.master.faults())
                .map(|(name, n)| format!("{name} {n}"))
                .collect();
            tracing::info!(
                cycles = l.cycle,
                unacknowledged = l.master.total_faults(),
                per_participant = faults.join(", "),
                "lockstep clock"
            );
        }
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
