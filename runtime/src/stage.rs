//! The stage helper every touchplan process uses: its node, its heartbeat, its wait.
//!
//! ```no_run
//! use touchplan_ipc::{Namespace, topics};
//! use touchplan_runtime::{Stage, StageState, Wake};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let mut stage = Stage::builder("filter").namespace(Namespace::default()).create()?;
//! let cycle = topics::CYCLE.listener(stage.node(), stage.namespace())?;
//! let token = stage.attach(&cycle)?;
//! stage.set_state(StageState::Running);
//! loop {
//!     match stage.wait(None)? {
//!         Wake::Terminate(_) => break,
//!         Wake::Ready(r) if r.contains(token) => {
//!             let started = stage.begin_cycle();
//!             cycle.try_wait(|_| {})?;
//!             // ... the stage's work for this cycle ...
//!             stage.end_cycle(started, 0, false);
//!         }
//!         _ => {}
//!     }
//! }
//! stage.shutdown(); // final heartbeat with state Stopping; dropping the node removes its files
//! # Ok(()) }
//! ```

use crate::PeriodicTimer;
use crate::waiter::{Token, WaitError, Waiter, Wake};
use iceoryx2::prelude::*;
use std::time::Duration;
use touchplan_ipc::StageState;
use touchplan_ipc::iox::{IoxConfigError, IoxSettings};
use touchplan_ipc::registry::topics;
use touchplan_ipc::services::{IoxNode, Namespace, Publisher, ServiceError};
use touchplan_ipc::time::monotonic_ns;
use touchplan_ipc::types::{Heartbeat, write_name};

/// What [`Stage::set_state`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transition {
    /// The state changed (and was reported).
    Changed,
    /// It was already the state.
    Unchanged,
    /// The change cannot happen ([`StageState::can_become`]); nothing changed.
    Refused,
}

/// Errors creating or running a stage.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    /// The iceoryx2 configuration could not be set up.
    #[error(transparent)]
    Config(#[from] IoxConfigError),
    /// The stage name is not a valid node name.
    #[error("invalid stage name {0:?}")]
    InvalidName(String),
    /// The node could not be created.
    #[error("cannot create the iceoryx2 node {name}: {reason}")]
    Node {
        /// Node name.
        name: String,
        /// iceoryx2's error.
        reason: String,
    },
    /// A service could not be opened.
    #[error(transparent)]
    Service(#[from] ServiceError),
    /// Waiting failed.
    #[error(transparent)]
    Wait(#[from] WaitError),
    /// The heartbeat timer failed.
    #[error(transparent)]
    Clock(#[from] crate::clock::ClockError),
    /// Signals could not be blocked.
    #[error("cannot block termination signals: {0}")]
    Signals(std::io::Error),
    /// The heartbeat could not be sent.
    #[error(transparent)]
    Port(#[from] touchplan_ipc::services::PortError),
    /// `/dev/shm` is (nearly) full.
    #[error(transparent)]
    Shm(#[from] crate::shm::ShmError),
    /// The lockstep clock's ports or configuration failed.
    #[error("lockstep clock: {0}")]
    Lockstep(#[from] crate::lockstep::LockstepError),
}

/// Creates an iceoryx2 node with touchplan's configuration and iceoryx2's own signal handling
/// switched off (tools and tests that are not stages use this directly). Refuses when
/// `/dev/shm` has less than [`crate::shm::MIN_FREE_BYTES`] free (a clear error instead of a
/// SIGBUS inside iceoryx2 later).
pub fn create_node(name: &str, settings: &IoxSettings) -> Result<IoxNode, StageError> {
    // Nothing iceoryx2 creates is ever accessible to another user, not even for a moment.
    crate::exit::restrict_umask();
    crate::shm::ensure_free(crate::shm::MIN_FREE_BYTES)?;
    let config = settings.config()?;
    let node_name = NodeName::new(name).map_err(|_| StageError::InvalidName(name.to_string()))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<touchplan_ipc::Service>()
        .map_err(|e| StageError::Node {
            name: name.to_string(),
            reason: format!("{e:?}"),
        })
        .inspect(|_| settings.restrict_global_mgmt())
}

/// How often a stage sends its heartbeat (the contract says at least every 10 ms).
pub const HEARTBEAT_PERIOD: Duration = Duration::from_millis(5);

/// Builds a [`Stage`].
#[derive(Debug, Clone)]
pub struct StageBuilder {
    name: String,
    namespace: Namespace,
    settings: Option<IoxSettings>,
    heartbeat_period: Duration,
}

impl StageBuilder {
    /// The namespace of every service the stage opens.
    pub fn namespace(mut self, ns: Namespace) -> Self {
        self.namespace = ns;
        self
    }

    /// iceoryx2 root and prefix (default: [`IoxSettings::from_env`]).
    pub fn iox_settings(mut self, settings: IoxSettings) -> Self {
        self.settings = Some(settings);
        self
    }

    /// Heartbeat period (default [`HEARTBEAT_PERIOD`]).
    pub fn heartbeat_period(mut self, period: Duration) -> Self {
        self.heartbeat_period = period;
        self
    }

    /// Blocks the termination signals, creates the node, the heartbeat publisher and the waiter,
    /// and sends the first heartbeat (state Starting). Started as a standby instance
    /// ([`STANDBY_ENV`]), it also blocks SIGUSR1 and beats as `<name>.standby` until
    /// [`Stage::standby`] is promoted.
    pub fn create(self) -> Result<Stage, StageError> {
        crate::signals::block_termination_signals().map_err(StageError::Signals)?;
        // The stage clock: real time, or lockstep when the launch says so (touchplan_ipc::time).
        touchplan_ipc::time::set_mode(touchplan_ipc::time::ClockMode::from_env());
        let promotion = if std::env::var_os(STANDBY_ENV).is_some_and(|v| v == "1") {
            Some(crate::signals::promotion_signalfd().map_err(StageError::Signals)?)
        } else {
            None
        };
        let settings = self.settings.unwrap_or_else(IoxSettings::from_env);
        let node = create_node(&self.name, &settings)?;
        let heartbeat = topics::HEARTBEAT.publisher(&node, &self.namespace)?;
        let mut waiter = Waiter::new()?;
        let hb_timer = PeriodicTimer::new(self.heartbeat_period)?;
        let hb_token = waiter.attach(&hb_timer)?;
        // The spin before blocking of the launch file (`rt.spin_us`); a standby spins only once
        // promoted (it would burn its CPU in the standby wait).
        if promotion.is_none() {
            waiter.set_spin_ns(crate::waiter::spin_from_env());
        }
        let mut beat = Heartbeat::default();
        if promotion.is_some() {
            write_name(&mut beat.stage, &format!("{}{STANDBY_SUFFIX}", self.name));
        } else {
            write_name(&mut beat.stage, &self.name);
        }
        beat.pid = std::process::id();
        let mut stage = Stage {
            name: self.name,
            namespace: self.namespace,
            settings,
            node,
            heartbeat,
            beat,
            waiter,
            hb_timer,
            hb_token,
            state: StageState::Starting,
            refused_transitions: 0,
            standing_by: promotion.is_some(),
            promotion,
        };
        stage.send_heartbeat()?;
        Ok(stage)
    }
}

/// A running stage: node, heartbeat, waiter and counters.
pub struct Stage {
    name: String,
    namespace: Namespace,
    settings: IoxSettings,
    node: IoxNode,
    heartbeat: Publisher<Heartbeat>,
    beat: Heartbeat,
    waiter: Waiter,
    hb_timer: PeriodicTimer,
    hb_token: Token,
    state: StageState,
    refused_transitions: u64,
    promotion: Option<std::os::fd::OwnedFd>,
    standing_by: bool,
}

/// Set to `1` in a stage's environment, it starts as a warm standby ([`Stage::standby`]).
pub const STANDBY_ENV: &str = "TOUCHPLAN_STANDBY";
/// The suffix of a standby instance's heartbeat name (`planner.standby`).
pub const STANDBY_SUFFIX: &str = ".standby";

/// The start of a cycle's work, from [`Stage::begin_cycle`].
#[derive(Debug, Clone, Copy)]
pub struct CycleStart(u64);

impl Stage {
    /// Starts building a stage named `name` (also its iceoryx2 node name).
    pub fn builder(name: &str) -> StageBuilder {
        StageBuilder {
            name: name.to_string(),
            namespace: Namespace::default(),
            settings: None,
            heartbeat_period: HEARTBEAT_PERIOD,
        }
    }

    /// The stage's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The stage's iceoryx2 node.
    pub fn node(&self) -> &IoxNode {
        &self.node
    }

    /// The namespace of its services.
    pub fn namespace(&self) -> &Namespace {
        &self.namespace
    }

    /// The iceoryx2 root and prefix in use.
    pub fn iox_settings(&self) -> &IoxSettings {
        &self.settings
    }

    /// The current state.
    pub fn state(&self) -> StageState {
        self.state
    }

    /// Reports Ready after giving every page of the stage's own writable shared memory its memory
    /// ([`crate::shm::populate`]): call it once every port is open. A full `/dev/shm` is then
    /// this error at start rather than a SIGBUS in the cycle later.
    pub fn ready(&mut self) -> Result<(), StageError> {
        let done = crate::shm::populate(&self.settings.prefix)?;
        if done.unsupported {
            tracing::debug!("MADV_POPULATE_WRITE unsupported: shared memory not prefaulted");
        }
        self.set_state(StageState::Ready);
        Ok(())
    }

    /// Changes the state if the change can happen ([`StageState::can_become`]); a change is
    /// reported at once (not at the next heartbeat). A refused one changes nothing, is counted
    /// ([`Stage::refused_transitions`]) and logged the first time: it is a stage's bug, never a
    /// reason to report a state the supervisor would misread (Running before Ready, anything
    /// after Stopping).
    pub fn set_state(&mut self, state: StageState) -> Transition {
        if state == self.state {
            return Transition::Unchanged;
        }
        if !self.state.can_become(state) {
            self.refused_transitions += 1;
            if self.refused_transitions == 1 {
                tracing::error!(from = %self.state, to = %state, "state change refused: it cannot happen (a bug of this stage)");
            }
            return Transition::Refused;
        }
        self.state = state;
        // A failed heartbeat is reported by the next one's absence; nothing to do here.
        let _ = self.send_heartbeat();
        Transition::Changed
    }

    /// State changes [`Stage::set_state`] refused so far.
    pub fn refused_transitions(&self) -> u64 {
        self.refused_transitions
    }

    /// Sets the error code the heartbeat reports (0 = none).
    pub fn set_error_code(&mut self, code: u32) {
        self.beat.error_code = code;
    }

    /// Attaches a source (iceoryx2 listener, timer, socket) to the stage's waiter.
    pub fn attach(&mut self, source: &impl FileDescriptorBased) -> Result<Token, StageError> {
        Ok(self.waiter.attach(source)?)
    }

    /// Attaches a raw file descriptor to the stage's waiter.
    pub fn attach_fd(&mut self, fd: std::os::fd::RawFd) -> Result<Token, StageError> {
        Ok(self.waiter.attach_fd(fd)?)
    }

    /// Waits for an attached source, a termination signal, or the absolute deadline
    /// (CLOCK_MONOTONIC ns). Heartbeats are sent from inside the wait as they fall due, and the
    /// wait also returns at every heartbeat tick (every [`HEARTBEAT_PERIOD`]) with `Wake::Ready`
    /// of the ready sources, possibly none: a stage drains its listeners and looks at its inputs
    /// at every wake, so that an event wake-up iceoryx2 0.10 lost (`runtime/tests/lost_wakeup.rs`)
    /// costs at most one heartbeat period instead of stalling the stage. Allocates nothing.
    pub fn wait(&mut self, deadline_ns: Option<u64>) -> Result<Wake, StageError> {
        match self.waiter.wait(deadline_ns)? {
            Wake::Ready(r) if r.contains(self.hb_token) => {
                if self.hb_timer.try_tick()?.is_some() {
                    self.send_heartbeat()?;
                }
                Ok(Wake::Ready(Ready::without(r, self.hb_token)))
            }
            w => Ok(w),
        }
    }

    /// The warm-standby point: call it after the stage has loaded its configuration and opened
    /// its inputs, before it creates its single-writer publishers. A normal instance returns
    /// `Ok(true)` at once. A standby instance (started with [`STANDBY_ENV`]` = 1` by the
    /// supervisor, next to the running one) reports Ready as `<name>.standby` and waits here until
    /// the supervisor promotes it with SIGUSR1 (its active twin died): then it takes the stage's
    /// own name, state Starting, and returns `Ok(true)` — the restart costs the publishers and
    /// one cycle instead of a process start. `Ok(false)`: a termination signal came first; end.
    pub fn standby(&mut self) -> Result<bool, StageError> {
        if !self.standing_by {
            return Ok(true);
        }
        let Some(fd) = self.promotion.take() else {
            return Ok(true);
        };
        use std::os::fd::AsRawFd;
        let token = self.waiter.attach_fd(fd.as_raw_fd())?;
        self.state = StageState::Ready;
        self.send_heartbeat()?;
        loop {
            match self.wait(None)? {
                Wake::Terminate(_) => return Ok(false),
                Wake::Ready(r) if r.contains(token) => {
                    while crate::signals::read_signal(&fd).is_some() {}
                    break;
                }
                _ => {}
            }
        }
        // SAFETY: removing our own key from the environment before any other thread reads it
        // (stages are single-threaded here).
        unsafe { std::env::remove_var(STANDBY_ENV) };
        write_name(&mut self.beat.stage, &self.name);
        self.state = StageState::Starting;
        self.send_heartbeat()?;
        // The signalfd stays attached and open (a second SIGUSR1 wakes nobody's token).
        self.promotion = Some(fd);
        self.standing_by = false;
        self.waiter.set_spin_ns(crate::waiter::spin_from_env());
        Ok(true)
    }

    /// Marks the start of a cycle's work.
    pub fn begin_cycle(&self) -> CycleStart {
        CycleStart(monotonic_ns())
    }

    /// Marks the end of a cycle's work: counts the cycle (`cycle` is its number, or 0),
    /// a deadline miss, and the compute time.
    pub fn end_cycle(&mut self, started: CycleStart, cycle: u64, missed: bool) {
        let dt = monotonic_ns().saturating_sub(started.0);
        self.beat.cycles += 1;
        self.beat.header.cycle = cycle;
        self.beat.last_compute_ns = dt;
        self.beat.worst_compute_ns = self.beat.worst_compute_ns.max(dt);
        if missed {
            self.beat.deadline_misses += 1;
        }
    }

    /// Counts deadline misses detected elsewhere (e.g. timer overruns).
    pub fn add_deadline_misses(&mut self, n: u64) {
        self.beat.deadline_misses += n;
    }

    /// The heartbeat as it will be sent next.
    pub fn heartbeat(&self) -> &Heartbeat {
        &self.beat
    }

    /// Sends a heartbeat now.
    pub fn send_heartbeat(&mut self) -> Result<(), StageError> {
        self.beat.state = self.state as u32;
        self.heartbeat.send(self.beat)?;
        Ok(())
    }

    /// Ends the stage: a last heartbeat with state Stopping. Dropping the stage afterwards removes
    /// its node (and every service only it held) from the iceoryx2 directories and /dev/shm.
    pub fn shutdown(&mut self) {
        self.state = StageState::Stopping;
        let _ = self.send_heartbeat();
        if self.waiter.spin_ns() > 0 {
            let c = self.waiter.spin_counters();
            tracing::info!(
                spin_us = self.waiter.spin_ns() / 1_000,
                caught = c.caught,
                blocked = c.blocked,
                spun_ms = c.spun_ns / 1_000_000,
                "spin before blocking"
            );
        }
    }
}

use crate::waiter::Ready;
impl Ready {
    /// `r` without `token`.
    pub(crate) fn without(r: Ready, token: Token) -> Ready {
        let mut out = r;
        out.remove(token);
        out
    }
}
