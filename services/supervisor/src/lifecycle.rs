//! The life cycle of one stage of a launch file as the supervisor sees it: plain data and
//! decisions, no processes. The watch ([`crate::watch`]) feeds it what happened (an instance
//! started, a heartbeat, an exit, time passing) and carries out the [`Action`]s it returns, so
//! every rule below is unit-tested without starting anything.
//!
//! ```text
//!            start order            Ready / Running           exit, silent, stalled, Fault
//! Pending ---------------> Starting ---------------> Up ----------------------------------+
//!                            ^  ^                                                          |
//!                            |  |  standby ready: Promote at once (no backoff)             |
//!                            |  +----------------------------------------------------------+
//!                            |     no standby: BackingOff (0, backoff, 2 backoff, ...)     |
//!                            +------ BackingOff <-----------------------------------------+
//!                                                 policy: Left | intensity / config: GivenUp
//! `touchplan restart`: Up -> Stopping (SIGTERM, SIGKILL at the stop timeout) -> Starting
//! ```
//!
//! - An instance that fails is replaced by its warm standby at once when one is ready
//!   (whatever the backoff: the backoff paces cold starts only); a new standby is started
//!   [`STANDBY_DELAY`] later. A promoted instance that fails too falls back to a cold start.
//! - The restart intensity (at most `max_restarts` in `restart_window_s`) counts promotions and
//!   cold starts alike; past it the stage is given up (power cut, the supervisor stops).
//! - An instance that exits with a configuration error ([`EX_CONFIG`], or [`EX_USAGE`]) before
//!   it ever reported Ready is not retried: starting it again cannot help. The stage is given up.
//! - A critical stage's failure cuts power at once (latched); a critical stage reporting Fault
//!   keeps running (it holds the bus) with power cut.

use crate::launch::StageSpec;
use crate::policy::{Decision, Ending, RestartTracker};
use std::time::{Duration, Instant};
use touchplan_ipc::{Heartbeat, StageState};
use touchplan_runtime::exit::{EX_CONFIG, EX_USAGE};

/// How long after a stage's (re)start its next warm standby is started.
pub const STANDBY_DELAY: Duration = Duration::from_millis(500);
/// The wait before retrying a start that failed to spawn (the command vanished, fork failed).
pub const SPAWN_RETRY: Duration = Duration::from_millis(100);

/// Where a stage stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Its turn in the start order has not come.
    Pending,
    /// An instance was started (or a standby promoted); it has not reported Ready yet.
    Starting,
    /// The instance reported Ready, Running or Degraded.
    Up,
    /// SIGTERM sent on request (`touchplan restart`); SIGKILL at `kill_at`; then started again.
    Stopping {
        /// When the instance is killed if it has not exited.
        kill_at: Instant,
    },
    /// Ended; the next instance starts at `at` (the restart backoff).
    BackingOff {
        /// When.
        at: Instant,
    },
    /// Ended, and its policy leaves it stopped.
    Left,
    /// Failed past its restart intensity, or with a configuration error.
    GivenUp,
}

impl Phase {
    /// Lower-case name.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Pending => "pending",
            Self::Starting => "starting",
            Self::Up => "up",
            Self::Stopping { .. } => "stopping",
            Self::BackingOff { .. } => "backing off",
            Self::Left => "left",
            Self::GivenUp => "given up",
        }
    }
}

/// The warm standby beside the instance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Standby {
    /// None (the stage has no standby, or none is due).
    None,
    /// One is to be started at this time.
    Due(Instant),
    /// Started, not yet Ready.
    Starting(u32),
    /// Ready to be promoted.
    Ready(u32),
}

/// What the watch must do for a stage.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Action {
    /// Start a new instance; report it with [`Lifecycle::started`] or
    /// [`Lifecycle::start_failed`].
    Spawn,
    /// Promote the ready standby (pid) with SIGUSR1: it is the instance now (already recorded
    /// here). Remove the dead instance's iceoryx2 resources first: the standby's single-writer
    /// publishers need its slots.
    Promote(u32),
    /// Start a warm standby; report it with [`Lifecycle::standby_started`].
    SpawnStandby,
    /// SIGKILL the current instance's process group and reap it.
    Kill,
    /// SIGTERM the current instance.
    Terminate,
    /// SIGKILL the standby (pid) and reap it.
    KillStandby(u32),
    /// Cut power for this reason (latched until the supervisor restarts).
    CutPower(String),
    /// Give up on the stage with this report: power cut, the supervisor stops.
    GiveUp(String),
}

/// How an instance ended, as the watch saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// It exited with this code.
    Code(i32),
    /// A signal ended it.
    Signal(i32),
    /// The watch killed it (silent, stalled, Fault, no exit after SIGTERM).
    Killed,
}

impl Exit {
    fn ending(self) -> Ending {
        match self {
            Self::Code(0) => Ending::Clean,
            _ => Ending::Failure,
        }
    }
}

/// The newest heartbeat of the current instance, as far as the rules need it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beat {
    /// Its state (None: a code this supervisor does not know).
    pub state: Option<StageState>,
    /// The whole heartbeat (for the status table).
    pub heartbeat: Heartbeat,
    /// When it came.
    pub at: Instant,
}

/// One stage's life cycle.
#[derive(Debug, Clone)]
pub struct Lifecycle {
    spec: StageSpec,
    phase: Phase,
    pid: u32,
    standby: Standby,
    started: Instant,
    beat: Option<Beat>,
    ever_ready: bool,
    /// The newest `cycles` of a Running beat and when it last changed.
    progress: Option<(u64, Instant)>,
    fault_seen: bool,
    tracker: RestartTracker,
    restarts: u32,
    note: String,
}

impl Lifecycle {
    /// A stage not started yet.
    pub fn new(spec: &StageSpec, now: Instant) -> Self {
        Self {
            spec: spec.clone(),
            phase: Phase::Pending,
            pid: 0,
            standby: Standby::None,
            started: now,
            beat: None,
            ever_ready: false,
            progress: None,
            fault_seen: false,
            tracker: RestartTracker::new(spec),
            restarts: 0,
            note: String::new(),
        }
    }

    /// The launch settings.
    pub fn spec(&self) -> &StageSpec {
        &self.spec
    }
    /// Where it stands.
    pub fn phase(&self) -> Phase {
        self.phase
    }
    /// The current instance's pid (0: none).
    pub fn pid(&self) -> u32 {
        self.pid
    }
    /// The standby.
    pub fn standby(&self) -> Standby {
        self.standby
    }
    /// The standby's pid (0: none).
    pub fn standby_pid(&self) -> u32 {
        match self.standby {
            Standby::Starting(p) | Standby::Ready(p) => p,
            _ => 0,
        }
    }
    /// Restarts so far (promotions and cold starts after the first start).
    pub fn restarts(&self) -> u32 {
        self.restarts
    }
    /// The newest heartbeat of the current instance.
    pub fn beat(&self) -> Option<&Beat> {
        self.beat.as_ref()
    }
    /// The supervisor's last note on the stage (why its instance ended, ...).
    pub fn note(&self) -> &str {
        &self.note
    }
    /// When the current instance was started (or promoted).
    pub fn started_at(&self) -> Instant {
        self.started
    }
    /// Whether an instance is alive (started, up or stopping).
    pub fn is_alive(&self) -> bool {
        matches!(
            self.phase,
            Phase::Starting | Phase::Up | Phase::Stopping { .. }
        )
    }
    /// Whether the instance reported Ready (or Running / Degraded).
    pub fn is_up(&self) -> bool {
        self.phase == Phase::Up
    }

    fn reset_instance(&mut self, pid: u32, now: Instant) {
        self.pid = pid;
        self.phase = Phase::Starting;
        self.started = now;
        self.beat = None;
        self.ever_ready = false;
        self.progress = None;
        self.fault_seen = false;
    }

    /// A cold start succeeded: instance `pid` runs.
    pub fn started(&mut self, pid: u32, now: Instant) {
        if self.phase != Phase::Pending {
            self.restarts += 1;
        }
        self.reset_instance(pid, now);
        if self.spec.standby && self.standby == Standby::None {
            self.standby = Standby::Due(now + STANDBY_DELAY);
        }
    }

    /// A start could not spawn the process; it is retried after [`SPAWN_RETRY`].
    pub fn start_failed(&mut self, why: &str, now: Instant) {
        self.note = why.to_string();
        self.pid = 0;
        self.phase = Phase::BackingOff {
            at: now + SPAWN_RETRY,
        };
    }

    /// The standby was started as `pid`.
    pub fn standby_started(&mut self, pid: u32) {
        self.standby = Standby::Starting(pid);
    }

    /// The standby could not be started, or it ended: another is due later.
    pub fn standby_gone(&mut self, now: Instant) {
        self.standby = if self.spec.standby {
            Standby::Due(now + STANDBY_DELAY * 4)
        } else {
            Standby::None
        };
    }

    /// A heartbeat of the standby.
    pub fn standby_beat(&mut self, state: Option<StageState>) {
        if let Standby::Starting(p) | Standby::Ready(p) = self.standby {
            self.standby = if state == Some(StageState::Ready) {
                Standby::Ready(p)
            } else {
                Standby::Starting(p)
            };
        }
    }

    /// A heartbeat of the current instance (its origin already checked by the watch).
    pub fn beat_from_instance(&mut self, hb: &Heartbeat, now: Instant) {
        let state = StageState::from_code(hb.state);
        self.beat = Some(Beat {
            state,
            heartbeat: *hb,
            at: now,
        });
        self.progress = match state {
            Some(StageState::Running | StageState::Degraded) => match self.progress {
                Some((c, t)) if c == hb.cycles => Some((c, t)),
                _ => Some((hb.cycles, now)),
            },
            _ => None,
        };
        // A Fault between two looks must not be hidden by a later beat.
        self.fault_seen |= state == Some(StageState::Fault);
        if matches!(
            state,
            Some(StageState::Ready | StageState::Running | StageState::Degraded)
        ) {
            self.ever_ready = true;
            if self.phase == Phase::Starting {
                self.phase = Phase::Up;
            }
        }
    }

    /// The current instance ended (`exit`) for `why`: what follows.
    pub fn exited(&mut self, exit: Exit, why: &str, now: Instant) -> Vec<Action> {
        let mut actions = Vec::new();
        self.note = why.to_string();
        let requested = matches!(self.phase, Phase::Stopping { .. });
        self.pid = 0;
        if requested {
            // `touchplan restart`: at once, not counted against the intensity.
            self.restart_now(now, &mut actions);
            return actions;
        }
        if self.spec.critical {
            actions.push(Action::CutPower(format!(
                "critical stage {} failed ({why})",
                self.spec.name
            )));
        }
        if let Exit::Code(code) = exit
            && (code == i32::from(EX_CONFIG) || code == i32::from(EX_USAGE))
            && !self.ever_ready
        {
            self.phase = Phase::GivenUp;
            actions.extend(self.drop_standby());
            actions.push(Action::GiveUp(format!(
                "stage {} cannot start: {} (exit {code}); not retried: fix the configuration",
                self.spec.name,
                if code == i32::from(EX_CONFIG) {
                    "configuration error"
                } else {
                    "command-line error"
                }
            )));
            return actions;
        }
        match self.tracker.on_end(exit.ending(), now) {
            Decision::Restart(delay) => match self.standby {
                // A ready standby is promoted at once, whatever the backoff.
                Standby::Ready(_) => self.promote(now, &mut actions),
                _ if delay.is_zero() => actions.push(Action::Spawn),
                _ => self.phase = Phase::BackingOff { at: now + delay },
            },
            Decision::Leave => {
                self.phase = Phase::Left;
                actions.extend(self.drop_standby());
            }
            Decision::GiveUp => {
                self.phase = Phase::GivenUp;
                actions.extend(self.drop_standby());
                actions.push(Action::GiveUp(format!(
                    "stage {} failed again ({why}) after {} restarts within {} s: giving up, power cut",
                    self.spec.name, self.spec.max_restarts, self.spec.restart_window_s
                )));
            }
        }
        if matches!(actions.last(), Some(Action::Spawn)) {
            // Spawned by the watch right away: the phase follows with `started`.
            self.phase = Phase::BackingOff { at: now };
        }
        actions
    }

    fn drop_standby(&mut self) -> Option<Action> {
        let pid = self.standby_pid();
        self.standby = Standby::None;
        (pid != 0).then_some(Action::KillStandby(pid))
    }

    fn promote(&mut self, now: Instant, actions: &mut Vec<Action>) {
        let Standby::Ready(pid) = self.standby else {
            return;
        };
        self.restarts += 1;
        self.reset_instance(pid, now);
        self.standby = if self.spec.standby {
            Standby::Due(now + STANDBY_DELAY)
        } else {
            Standby::None
        };
        actions.push(Action::Promote(pid));
    }

    fn restart_now(&mut self, now: Instant, actions: &mut Vec<Action>) {
        if matches!(self.standby, Standby::Ready(_)) {
            self.promote(now, actions);
        } else {
            self.phase = Phase::BackingOff { at: now };
            actions.push(Action::Spawn);
        }
    }

    /// The promotion signal could not be delivered (the standby died meanwhile): a cold start.
    pub fn promote_failed(&mut self, now: Instant) -> Vec<Action> {
        self.pid = 0;
        self.phase = Phase::BackingOff { at: now };
        vec![Action::Spawn]
    }

    /// The stage's turn in the start order.
    pub fn start(&mut self) -> Vec<Action> {
        if self.phase == Phase::Pending {
            vec![Action::Spawn]
        } else {
            Vec::new()
        }
    }

    /// Time passes: timeouts of the instance, due restarts and standbys. `running`: the
    /// pipeline is up (standbys are started only then).
    pub fn tick(&mut self, now: Instant, running: bool) -> Vec<Action> {
        let mut actions = Vec::new();
        match self.phase {
            Phase::BackingOff { at } if at <= now => {
                actions.push(Action::Spawn);
                return actions;
            }
            Phase::Stopping { kill_at } if kill_at <= now => {
                actions.push(Action::Kill);
                actions.extend(self.exited(Exit::Killed, "killed: no exit after SIGTERM", now));
                return actions;
            }
            Phase::Starting | Phase::Up => {}
            _ => return actions,
        }
        if let Some(why) = self.failure(now) {
            actions.push(Action::Kill);
            actions.extend(self.exited(Exit::Killed, &why, now));
            return actions;
        }
        if std::mem::take(&mut self.fault_seen)
            || self
                .beat
                .is_some_and(|b| b.state == Some(StageState::Fault))
        {
            let code = self.beat.map_or(0, |b| b.heartbeat.error_code);
            if self.spec.critical {
                let msg = format!("stage {} reports Fault (error code {code})", self.spec.name);
                self.note = msg.clone();
                actions.push(Action::CutPower(msg));
            } else {
                actions.push(Action::Kill);
                actions.extend(self.exited(
                    Exit::Killed,
                    &format!("reported Fault (error code {code})"),
                    now,
                ));
                return actions;
            }
        }
        if running
            && let Standby::Due(at) = self.standby
            && at <= now
            && self.phase == Phase::Up
        {
            actions.push(Action::SpawnStandby);
        }
        actions
    }

    /// Why the instance must be ended now, if it must: silent past its heartbeat timeout (or
    /// no Ready within its start timeout), or stalled (beating Running, cycles standing still).
    fn failure(&self, now: Instant) -> Option<String> {
        let hb = Duration::from_millis(self.spec.heartbeat_timeout_ms);
        let start_grace = Duration::from_secs_f64(self.spec.start_timeout_s);
        // Until it reports Ready a stage may be busy setting up (config, model, services)
        // between beats: the start timeout applies, the heartbeat timeout after that.
        let setting_up = self.phase == Phase::Starting;
        match (self.beat, setting_up) {
            (Some(b), false) if now.duration_since(b.at) > hb => {
                return Some(format!(
                    "heartbeat silent for more than {} ms",
                    self.spec.heartbeat_timeout_ms
                ));
            }
            (Some(b), true) if now.duration_since(b.at) > start_grace => {
                return Some(format!(
                    "heartbeat silent for more than {} s while starting",
                    self.spec.start_timeout_s
                ));
            }
            (None, _) if now.duration_since(self.started) > start_grace => {
                return Some(format!(
                    "no heartbeat within {} s of start",
                    self.spec.start_timeout_s
                ));
            }
            _ => {}
        }
        let stall = Duration::from_millis(self.spec.stall_timeout_ms);
        if let Some((cycles, since)) = self.progress
            && self.spec.stall_timeout_ms > 0
            && now.duration_since(since) > stall
        {
            return Some(format!(
                "stalled: beating, but cycles stuck at {cycles} for more than {} ms",
                self.spec.stall_timeout_ms
            ));
        }
        None
    }

    /// `touchplan restart`: SIGTERM now, SIGKILL after `stop_timeout`, then started again at
    /// once (not counted against the restart intensity). `power_on`: the relay is energized
    /// (a critical stage is then refused: restarting it would cut power).
    pub fn request_restart(
        &mut self,
        now: Instant,
        stop_timeout: Duration,
        power_on: bool,
    ) -> Result<Vec<Action>, String> {
        let name = &self.spec.name;
        match self.phase {
            Phase::Starting | Phase::Up => {}
            Phase::Stopping { .. } => return Err(format!("{name} is already restarting")),
            Phase::GivenUp => return Err(format!("{name} was given up")),
            Phase::Pending => return Err(format!("{name} has not been started yet")),
            Phase::BackingOff { .. } | Phase::Left => {
                self.phase = Phase::BackingOff { at: now };
                return Ok(vec![Action::Spawn]);
            }
        }
        if self.spec.critical && power_on {
            return Err(format!(
                "{name} is critical: restarting it would cut power; stop the pipeline instead"
            ));
        }
        self.phase = Phase::Stopping {
            kill_at: now + stop_timeout,
        };
        Ok(vec![Action::Terminate])
    }

    /// The earliest time [`Lifecycle::tick`] has something to do for a timer (a backoff, a kill
    /// deadline, a standby).
    ///
    /// A standby that is due counts only where [`Lifecycle::tick`] would start it (the pipeline
    /// `running` and this instance Up): a due time in the past that `check` does not act on
    /// would make the watch loop spin (found under SCHED_FIFO: a spinning watch thread starved
    /// the other stages on its CPU for a second).
    pub fn next_due(&self, running: bool) -> Option<Instant> {
        let phase = match self.phase {
            Phase::BackingOff { at } => Some(at),
            Phase::Stopping { kill_at } => Some(kill_at),
            _ => None,
        };
        let standby = match self.standby {
            Standby::Due(at) if running && self.phase == Phase::Up => Some(at),
            _ => None,
        };
        phase.into_iter().chain(standby).min()
    }
}

#[cfg(test)]
mod tests;
