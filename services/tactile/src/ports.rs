//! The tactile stage's ports: the frame source (the sim bus over iceoryx2, SocketCAN or a
//! candump replay), the trusted joint state and the `tactile` publisher around a
//! [`TactileStage`]. Every wake reads the newest joint state, steps every frame that came, then
//! steps once without a frame (the staleness check), and logs the health changes it reports.

use crate::RawFrame;
use crate::source::{
    CanSource, CandumpReplay, Pacing, ReplayOptions, SocketCanSource, SourceError,
};
use crate::stage::{Health, TactileInputs, TactileOutputs, TactileStage, raw_frame};
use std::path::PathBuf;
use std::time::Duration;
use touchplan_ipc::iceoryx2::port::listener::Listener;
use touchplan_ipc::trust::Trust;
use touchplan_ipc::{
    CanFrame, JointState, Namespace, PortError, Publisher, Service, ServiceError, StageState,
    Subscriber, TactileSample, drain, monotonic_ns, topics,
};
use touchplan_runtime::cycle::{CycleStep, CycleTime};
use touchplan_runtime::lockstep::{Acker, Follower, LockstepError};
use touchplan_runtime::{ClockError, PeriodicTimer, Stage, StageError, Token, Wake};

/// Where the frames come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SourceKind {
    /// The simulator's CAN bus over iceoryx2.
    Sim,
    /// A SocketCAN interface (target).
    Socketcan,
    /// A `candump -L` log, paced by its timestamps.
    Replay,
}

/// The frame source to open.
#[derive(Clone, Debug)]
pub enum Source {
    /// The sim bus (event-driven).
    Sim,
    /// A SocketCAN interface (polled every 1 ms).
    Socketcan(String),
    /// A candump log (polled every 1 ms, paced by its timestamps).
    Replay(PathBuf),
}

/// The stage's command-line flags that choose the frame source (`--source`, `--interface`,
/// `--replay`), for `#[command(flatten)]`.
#[derive(Clone, Debug, clap::Args)]
pub struct SourceArgs {
    /// Where the frames come from.
    #[arg(long = "source", value_enum, default_value_t = SourceKind::Sim)]
    pub kind: SourceKind,
    /// SocketCAN interface (with --source socketcan).
    #[arg(long, default_value = "can0")]
    pub interface: String,
    /// candump -L log (with --source replay).
    #[arg(long)]
    pub replay: Option<PathBuf>,
}

impl SourceArgs {
    /// The source the flags name (`None`: `--source replay` without `--replay FILE`).
    pub fn source(&self) -> Option<Source> {
        Source::of(self.kind, &self.interface, self.replay.as_deref())
    }
}

impl Source {
    /// The source `kind` names: the sim bus, SocketCAN `interface`, or the log `replay`
    /// (`None`: `--source replay` without `--replay FILE`).
    pub fn of(kind: SourceKind, interface: &str, replay: Option<&std::path::Path>) -> Option<Self> {
        Some(match kind {
            SourceKind::Sim => Source::Sim,
            SourceKind::Socketcan => Source::Socketcan(interface.to_string()),
            SourceKind::Replay => Source::Replay(replay?.to_path_buf()),
        })
    }
}

/// Errors of the tactile stage's ports.
#[derive(Debug, thiserror::Error)]
pub enum PortsError {
    /// The stage, a service or a port failed.
    #[error(transparent)]
    Stage(#[from] StageError),
    /// The frame source failed.
    #[error(transparent)]
    Source(#[from] SourceError),
    /// The lockstep clock's ports failed.
    #[error("lockstep clock: {0}")]
    Lockstep(#[from] LockstepError),
}

impl From<PortError> for PortsError {
    fn from(e: PortError) -> Self {
        Self::Stage(e.into())
    }
}

impl From<ServiceError> for PortsError {
    fn from(e: ServiceError) -> Self {
        Self::Stage(e.into())
    }
}

impl From<ClockError> for PortsError {
    fn from(e: ClockError) -> Self {
        Self::Stage(e.into())
    }
}

/// A polled source with its 1 ms timer.
struct Polled {
    source: Box<dyn CanSource>,
    timer: PeriodicTimer,
    token: Option<Token>,
}

/// The tactile stage's ports.
pub struct TactilePorts {
    joints: Subscriber<JointState>,
    trust: Trust,
    can_event: Listener<Service>,
    sim_bus: Option<Subscriber<CanFrame>>,
    polled: Option<Polled>,
    samples: Option<Publisher<TactileSample>>,
    inputs: TactileInputs,
    out: TactileOutputs,
    // lockstep: the master's bus ticks in, this stage's acknowledgements out
    lockstep: Option<(Follower, Acker)>,
}

impl TactilePorts {
    /// The subscriptions and the frame source (before the standby).
    pub fn open(stage: &Stage, ns: &Namespace, source: &Source) -> Result<Self, PortsError> {
        let node = stage.node();
        let mut sim_bus = None;
        let mut polled = None;
        let other: Option<Box<dyn CanSource>> = match source {
            Source::Sim => {
                sim_bus = Some(topics::CAN_BUS.subscriber(node, ns, 64)?);
                None
            }
            Source::Socketcan(interface) => Some(Box::new(SocketCanSource::open(interface)?)),
            Source::Replay(path) => Some(Box::new(CandumpReplay::open(
                path,
                ReplayOptions {
                    pacing: Pacing::Timestamps { speed: 1.0 },
                    device: None,
                },
            )?)),
        };
        if let Some(source) = other {
            polled = Some(Polled {
                source,
                timer: PeriodicTimer::new(Duration::from_millis(1))?,
                token: None,
            });
        }
        Ok(Self {
            joints: topics::JOINT_STATE.subscriber(node, ns, 1)?,
            trust: Trust::open(node, ns)?,
            can_event: topics::CAN_BUS_EVENT.listener(node, ns)?,
            sim_bus,
            polled,
            samples: None,
            inputs: TactileInputs::default(),
            out: TactileOutputs::default(),
            lockstep: None,
        })
    }

    /// The publisher, once promoted (`stage.standby()` returned true); the CAN event and the
    /// poll timer attached to the stage's waiter.
    pub fn open_outputs(&mut self, stage: &mut Stage, ns: &Namespace) -> Result<(), PortsError> {
        self.samples = Some(topics::TACTILE.publisher(stage.node(), ns)?);
        stage.attach(&self.can_event)?;
        if touchplan_ipc::time::is_lockstep() {
            // A bus reader of the lockstep clock: the frames of cycle k, then the acknowledgement.
            let follower = Follower::open(stage.node(), ns)?;
            stage.attach(follower.listener())?;
            self.lockstep = Some((follower, Acker::open(stage.node(), ns, stage.name())?));
        }
        if let Some(p) = &mut self.polled {
            p.token = Some(stage.attach(&p.timer)?);
        }
        Ok(())
    }

    /// The deadline of the next wait (the staleness check; at least 100 us ahead). In lockstep
    /// none: staleness is judged at the master's bus ticks, on their virtual time.
    pub fn deadline(&self, tactile: &TactileStage) -> Option<u64> {
        match self.lockstep {
            Some(_) => None,
            None => Some(tactile.deadline().max(monotonic_ns() + 100_000)),
        }
    }

    /// Handles one wake. `false`: terminate.
    pub fn on_wake(
        &mut self,
        wake: Wake,
        stage: &mut Stage,
        tactile: &mut TactileStage,
    ) -> Result<bool, PortsError> {
        match wake {
            Wake::Terminate(sig) => {
                tracing::info!(sig, "terminating");
                return Ok(false);
            }
            Wake::Ready(r) => {
                self.trust.refresh()?;
                // a newer joint state replaces one no step took yet (the steps consume it)
                if let Some(js) = self.joints.latest_trusted(&self.trust)? {
                    self.inputs.joint_state = Some(js);
                }
                // At every wake, not only on the CAN event: a lost event wake-up (iceoryx2
                // 0.10, runtime/tests/lost_wakeup.rs) costs one heartbeat period at most.
                drain(&self.can_event)?;
                // (in lockstep the frames are taken at the master's bus ticks only)
                if let Some(bus) = self.sim_bus.as_ref().filter(|_| self.lockstep.is_none()) {
                    while let Some(f) = bus.next()? {
                        // in lockstep the frame's time (the tick it was sent in) is the clock's
                        touchplan_ipc::time::advance_to(f.header.t_produced_ns);
                        Self::frame(
                            &mut self.inputs,
                            &mut self.out,
                            &mut self.samples,
                            stage,
                            tactile,
                            raw_frame(&f),
                        )?;
                    }
                }
                if let Some(p) = &mut self.polled
                    && p.token.is_some_and(|t| r.contains(t))
                {
                    p.timer.try_tick()?;
                    while let Some(raw) = p.source.recv(Duration::ZERO)? {
                        Self::frame(
                            &mut self.inputs,
                            &mut self.out,
                            &mut self.samples,
                            stage,
                            tactile,
                            raw,
                        )?;
                    }
                }
            }
            Wake::Deadline => {}
        }
        if self.lockstep.is_some() {
            return self.lockstep_ticks(stage, tactile);
        }
        self.staleness_check(stage, tactile)?;
        Ok(true)
    }

    /// Lockstep: per bus tick of the master, the frames sent before it (all of its cycle) with
    /// the newest joint state (the previous cycle's), the staleness check at its virtual time,
    /// then the acknowledgement.
    fn lockstep_ticks(
        &mut self,
        stage: &mut Stage,
        tactile: &mut TactileStage,
    ) -> Result<bool, PortsError> {
        loop {
            let Some((follower, _)) = &mut self.lockstep else {
                return Ok(true);
            };
            let Some(tick) = follower.next_tick()? else {
                return Ok(true);
            };
            if tick.phase != touchplan_ipc::ClockTick::BUS {
                continue;
            }
            // The joint state the frames of cycle k go with: k-1's, the newest there is (k's
            // comes after this stage's acknowledgement), read now: this wake may have begun
            // before it came.
            self.trust.refresh()?;
            if let Some(js) = self.joints.latest_trusted(&self.trust)? {
                self.inputs.joint_state = Some(js);
            }
            if let Some(bus) = &self.sim_bus {
                while let Some(f) = bus.next()? {
                    touchplan_ipc::time::advance_to(f.header.t_produced_ns);
                    let raw = raw_frame(&f);
                    let (inputs, out, samples) =
                        (&mut self.inputs, &mut self.out, &mut self.samples);
                    Self::frame(inputs, out, samples, stage, tactile, raw)?;
                }
            }
            touchplan_ipc::time::advance_to(tick.header.t_cycle_ns);
            self.staleness_check(stage, tactile)?;
            if let Some((_, acker)) = &mut self.lockstep {
                acker.ack(tick.header.cycle, tick.phase)?;
            }
        }
    }

    /// A step without a frame at the stage clock's time: a stale sample when the data are late,
    /// and the health change in the log and the state.
    fn staleness_check(
        &mut self,
        stage: &mut Stage,
        tactile: &mut TactileStage,
    ) -> Result<(), PortsError> {
        self.inputs.frame = None;
        tactile.step(
            CycleTime::new(0, touchplan_ipc::time::now_ns()),
            &self.inputs,
            &mut self.out,
        );
        self.inputs.joint_state = None;
        if let (Some(s), Some(p)) = (self.out.stale, &mut self.samples) {
            p.send(s)?;
        }
        match self.out.health {
            Some(Health::Stale { age_ns }) => {
                tracing::warn!(age_ms = age_ns as f64 / 1e6, "tactile data stale");
                stage.set_state(StageState::Degraded);
            }
            Some(Health::Fresh { was_stale }) => {
                if was_stale {
                    tracing::info!("tactile data fresh again");
                }
                stage.set_state(StageState::Running);
            }
            None => {}
        }
        Ok(())
    }

    /// One frame through the stage, its sample sent.
    fn frame(
        inputs: &mut TactileInputs,
        out: &mut TactileOutputs,
        samples: &mut Option<Publisher<TactileSample>>,
        stage: &mut Stage,
        tactile: &mut TactileStage,
        raw: RawFrame,
    ) -> Result<(), PortsError> {
        let started = stage.begin_cycle();
        inputs.frame = Some(raw);
        tactile.step(
            CycleTime::new(0, touchplan_ipc::time::now_ns()),
            inputs,
            out,
        );
        // the joint state is taken by the first step of the wake
        inputs.joint_state = None;
        if let Some(s) = out.sample {
            if let Some(p) = samples {
                p.send(s)?;
            }
            stage.end_cycle(started, s.header.cycle, false);
        }
        Ok(())
    }

    /// The end: the decoder's counters logged.
    pub fn finish(&self, tactile: &TactileStage) {
        let st = tactile.decoder().stats();
        tracing::info!(
            frames = st.frames,
            readings = st.readings,
            dropped = st.dropped(),
            "tactile stage ends"
        );
    }
}
