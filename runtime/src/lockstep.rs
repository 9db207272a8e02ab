//! The lockstep clock across processes: the cycle master's side ([`Master`]), a participant's
//! acknowledgement ([`Acker`]) and a follower of the master's phases ([`Follower`]).
//!
//! In lockstep (the launch file's `[clock] mode = "lockstep"`: the supervisor sets
//! [`touchplan_ipc::time::CLOCK_ENV`] and [`LOCKSTEP_ENV`] for every stage) the ethercat stage
//! issues tick k+1 only when every participant has acknowledged cycle k, phase by phase
//! (the protocol: [`touchplan_ipc::ClockTick`]): the bus readers (tactile) after the bus
//! exchange, the stages reading the joint state (filter, planner) after their outputs, the
//! observers (an experiment's recorder and goal sender) after they have seen the whole cycle.
//! Every stamp is the tick's virtual time ([`touchplan_ipc::time`]), so a run is the same on
//! any host; it goes as fast as the stages compute.
//!
//! Each phase's wait is bounded ([`LockstepConfig::wait_ns`]): a participant that does not
//! acknowledge in time is a fault of that participant, named and counted by the master, and the
//! cycle goes on (the run is then no longer deterministic, and says so). An observer holds the
//! clock only in lockstep, where waiting costs a result nothing; in real time nothing waits for
//! an observer. The first tick waits (unbounded) for the supervisor to report Running (under a
//! supervisor: every stage Ready, power on) and for every observer to acknowledge the start
//! cycle: a run starts when the whole pipeline and everyone who watches it is there.
//!
//! ```
//! use touchplan_runtime::lockstep::LockstepConfig;
//! let cfg = LockstepConfig::parse("wait_ms=150;bus=tactile;cycle=filter,planner;observers=").unwrap();
//! assert_eq!(cfg.cycle, ["filter", "planner"]);
//! assert_eq!(cfg.to_env(), "wait_ms=150;bus=tactile;cycle=filter,planner;observers=");
//! ```

use touchplan_ipc::iceoryx2::port::listener::Listener;
use touchplan_ipc::iceoryx2::port::notifier::Notifier;
use touchplan_ipc::{
    ClockAck, ClockTick, IoxNode, Namespace, PortError, Publisher, Service, ServiceError,
    Subscriber, drain, monotonic_ns, notify, topics,
};

/// The environment variable with the lockstep participants and the wait
/// (`wait_ms=150;bus=tactile;cycle=filter,planner;observers=experiment,recorder;supervised=1`),
/// set by the supervisor from the launch file's `[clock]` table.
pub const LOCKSTEP_ENV: &str = "TOUCHPLAN_LOCKSTEP";

/// The default bound of a phase's wait (ms): below the supervisor's default heartbeat timeout
/// (200 ms), since the bus exchange's answer wait blocks the master's heartbeat.
pub const DEFAULT_WAIT_MS: u64 = 150;

/// Phases a [`Master`] waits through per cycle, in order.
const PHASES: [u32; 3] = [ClockTick::BUS, ClockTick::CYCLE, ClockTick::DONE];

/// Errors of the lockstep configuration and ports.
#[derive(Debug, thiserror::Error)]
pub enum LockstepError {
    /// [`LOCKSTEP_ENV`] does not parse.
    #[error("{LOCKSTEP_ENV}={value:?}: {reason}")]
    Config {
        /// The value.
        value: String,
        /// Why.
        reason: String,
    },
    /// A service could not be opened.
    #[error(transparent)]
    Service(#[from] ServiceError),
    /// A send or receive failed.
    #[error(transparent)]
    Port(#[from] PortError),
}

/// Who the master waits for, and how long.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LockstepConfig {
    /// The bound of each phase's wait (ns).
    pub wait_ns: u64,
    /// Participants of the bus phase (they read the bus's output of the cycle: tactile).
    pub bus: Vec<String>,
    /// Participants of the cycle phase (they read the joint state: filter, planner).
    pub cycle: Vec<String>,
    /// Observers (the done phase; they hold the first tick until they are there).
    pub observers: Vec<String>,
    /// The first tick also waits for the supervisor to report Running (every stage Ready,
    /// power on): set by the supervisor, so that a run starts with the whole pipeline there.
    pub supervised: bool,
}

impl Default for LockstepConfig {
    fn default() -> Self {
        Self {
            wait_ns: DEFAULT_WAIT_MS * 1_000_000,
            bus: vec!["tactile".into()],
            cycle: vec!["filter".into(), "planner".into()],
            observers: Vec::new(),
            supervised: false,
        }
    }
}

impl LockstepConfig {
    /// The configuration of [`LOCKSTEP_ENV`] (unset: [`LockstepConfig::default`]).
    pub fn from_env() -> Result<Self, LockstepError> {
        match std::env::var(LOCKSTEP_ENV) {
            Ok(v) => Self::parse(&v),
            Err(_) => Ok(Self::default()),
        }
    }

    /// Parses `key=value;...` (keys `wait_ms`, `bus`, `cycle`, `observers`; lists comma
    /// separated; a missing key keeps its default).
    pub fn parse(text: &str) -> Result<Self, LockstepError> {
        let err = |reason: String| LockstepError::Config {
            value: text.to_string(),
            reason,
        };
        let mut cfg = Self::default();
        for part in text.split(';').map(str::trim).filter(|p| !p.is_empty()) {
            let Some((key, value)) = part.split_once('=') else {
                return Err(err(format!("{part:?} is not key=value")));
            };
            let list = || -> Vec<String> {
                (value.split(','))
                    .map(str::trim)
                    .filter(|s| !s.is_empty())
                    .map(String::from)
                    .collect()
            };
            match key.trim() {
                "wait_ms" => {
                    let ms: u64 = value
                        .trim()
                        .parse()
                        .map_err(|e| err(format!("wait_ms: {e}")))?;
                    if !(1..=60_000).contains(&ms) {
                        return Err(err(format!("wait_ms = {ms}: must be 1..=60000")));
                    }
                    cfg.wait_ns = ms * 1_000_000;
                }
                "bus" => cfg.bus = list(),
                "cycle" => cfg.cycle = list(),
                "observers" => cfg.observers = list(),
                "supervised" => cfg.supervised = value.trim() == "1",
                other => return Err(err(format!("unknown key {other:?}"))),
            }
        }
        let all = cfg.bus.iter().chain(&cfg.cycle).chain(&cfg.observers);
        if all.clone().count() > 63 {
            return Err(err("more than 63 participants".into()));
        }
        for (i, name) in all.clone().enumerate() {
            if all.clone().take(i).any(|n| n == name) {
                return Err(err(format!("{name:?} is named twice")));
            }
            if name.len() >= touchplan_ipc::STAGE_NAME_LEN {
                return Err(err(format!("{name:?} is longer than 31 bytes")));
            }
        }
        Ok(cfg)
    }

    /// The [`LOCKSTEP_ENV`] value of this configuration.
    pub fn to_env(&self) -> String {
        format!(
            "wait_ms={};bus={};cycle={};observers={}{}",
            self.wait_ns / 1_000_000,
            self.bus.join(","),
            self.cycle.join(","),
            self.observers.join(","),
            if self.supervised { ";supervised=1" } else { "" }
        )
    }

    fn phase(&self, phase: u32) -> &[String] {
        match phase {
            ClockTick::BUS => &self.bus,
            ClockTick::CYCLE => &self.cycle,
            _ => &self.observers,
        }
    }
}

/// A participant's acknowledgements (`clock/ack` and its event).
pub struct Acker {
    name: String,
    acks: Publisher<ClockAck>,
    event: Notifier<Service>,
}

impl Acker {
    /// Acknowledgements as `name` (a stage's name from the launch file, or an observer's).
    pub fn open(node: &IoxNode, ns: &Namespace, name: &str) -> Result<Self, LockstepError> {
        Ok(Self {
            name: name.to_string(),
            acks: topics::CLOCK_ACK.publisher(node, ns)?,
            event: topics::CLOCK_ACK_EVENT.notifier(node, ns)?,
        })
    }

    /// `phase` of `cycle` is done here: everything this participant sends for it is out.
    /// Allocates nothing.
    pub fn ack(&mut self, cycle: u64, phase: u32) -> Result<(), LockstepError> {
        self.ack_until(cycle, phase, 0)
    }

    /// An observer's acknowledgement of the done phase of `cycle`, with the next cycle it must
    /// see: the master does not wait for it before `resume_cycle` (0: the next cycle).
    pub fn ack_until(
        &mut self,
        cycle: u64,
        phase: u32,
        resume_cycle: u64,
    ) -> Result<(), LockstepError> {
        let mut a = ClockAck::new(cycle, phase, &self.name);
        a.resume_cycle = resume_cycle;
        self.acks.send(a)?;
        notify(&self.event)?;
        Ok(())
    }
}

/// A follower of the master's phases (`clock/tick` and its event): bus readers and observers.
pub struct Follower {
    ticks: Subscriber<ClockTick>,
    event: Listener<Service>,
}

impl Follower {
    /// Follows the master of `ns` (attach [`Follower::listener`] to the stage's waiter).
    pub fn open(node: &IoxNode, ns: &Namespace) -> Result<Self, LockstepError> {
        Ok(Self {
            ticks: topics::CLOCK.subscriber(node, ns, 16)?,
            event: topics::CLOCK_EVENT.listener(node, ns)?,
        })
    }

    /// The event to wait on.
    pub fn listener(&self) -> &Listener<Service> {
        &self.event
    }

    /// Blocks until the master publishes a tick, at most `timeout`.
    pub fn wait(&self, timeout: std::time::Duration) -> Result<(), LockstepError> {
        (self.event.timed_wait(|_| {}, timeout))
            .map_err(|e| PortError::Receive(format!("clock event: {e:?}")))?;
        Ok(())
    }

    /// The next phase tick, oldest first (drains the event too).
    pub fn next_tick(&mut self) -> Result<Option<ClockTick>, LockstepError> {
        drain(&self.event)?;
        Ok(self.ticks.next()?)
    }
}

/// What a [`Master`]'s phase wait came to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PhaseWait {
    /// Still waiting (until the deadline).
    Pending,
    /// Every participant acknowledged.
    Complete,
    /// The bound passed: the participants whose bits are set in the mask did not acknowledge
    /// ([`Master::missing`] names them).
    TimedOut(u64),
}

/// The cycle master's side of the lockstep clock: phase ticks out, acknowledgements in.
pub struct Master {
    cfg: LockstepConfig,
    ticks: Publisher<ClockTick>,
    tick_event: Notifier<Service>,
    acks: Subscriber<ClockAck>,
    ack_event: Listener<Service>,
    // The phase being waited for: (cycle, phase, bits still missing, deadline; 0 = none).
    cycle: u64,
    phase: u32,
    missing: u64,
    deadline_ns: u64,
    faults: Vec<u64>,
    // observers that left (ClockTick::LEAVE)
    left: u64,
    // per observer, the next cycle it must see (ClockAck::resume_cycle)
    resume: Vec<u64>,
}

impl Master {
    /// The master's ports on `node` (attach [`Master::listener`] to the stage's waiter).
    pub fn open(
        node: &IoxNode,
        ns: &Namespace,
        cfg: LockstepConfig,
    ) -> Result<Self, LockstepError> {
        let n = cfg.bus.len() + cfg.cycle.len() + cfg.observers.len();
        let cfg_observers = cfg.observers.len();
        Ok(Self {
            ticks: topics::CLOCK.publisher(node, ns)?,
            tick_event: topics::CLOCK_EVENT.notifier(node, ns)?,
            acks: topics::CLOCK_ACK.subscriber(node, ns, 64)?,
            ack_event: topics::CLOCK_ACK_EVENT.listener(node, ns)?,
            cfg,
            cycle: 0,
            phase: 0,
            missing: 0,
            deadline_ns: 0,
            faults: vec![0; n],
            left: 0,
            resume: vec![0; cfg_observers],
        })
    }

    /// The configuration.
    pub fn config(&self) -> &LockstepConfig {
        &self.cfg
    }

    /// The acknowledgement event.
    pub fn listener(&self) -> &Listener<Service> {
        &self.ack_event
    }

    /// Publishes the master's tick of `phase` of `cycle` at virtual time `t_ns`, the cycle's
    /// period `period_ns` (the bus and done phases; the cycle phase's tick is the joint state).
    pub fn tick(
        &mut self,
        cycle: u64,
        t_ns: u64,
        period_ns: u64,
        phase: u32,
    ) -> Result<(), LockstepError> {
        let mut t = ClockTick {
            phase,
            period_ns: u32::try_from(period_ns).unwrap_or(u32::MAX),
            ..ClockTick::default()
        };
        t.header.cycle = cycle;
        t.header.t_cycle_ns = t_ns;
        self.ticks.send(t)?;
        notify(&self.tick_event)?;
        Ok(())
    }

    /// Starts waiting for `phase` of `cycle`: bounded by the configured wait, or without a bound
    /// (`bounded = false`: the observers' cycle 0). Acknowledgements already here count.
    pub fn begin(&mut self, cycle: u64, phase: u32, bounded: bool) {
        let (offset, n) = self.range(phase);
        self.cycle = cycle;
        self.phase = phase;
        self.missing = (((1u64 << n) - 1) << offset) & !self.left;
        if phase == ClockTick::DONE {
            // observers that asked not to be waited for before a later cycle
            for (i, &r) in self.resume.iter().enumerate() {
                if r > cycle {
                    self.missing &= !(1u64 << (offset + i));
                }
            }
        }
        self.deadline_ns = if bounded {
            monotonic_ns() + self.cfg.wait_ns
        } else {
            u64::MAX
        };
    }

    /// The deadline of the pending wait (CLOCK_MONOTONIC ns; `None`: none bounded).
    pub fn deadline(&self) -> Option<u64> {
        (self.missing != 0 && self.deadline_ns != u64::MAX).then_some(self.deadline_ns)
    }

    /// Reads the acknowledgements that came and says where the pending wait is. A timed-out
    /// wait counts a fault for every participant missing and ends the wait. Allocates nothing.
    pub fn poll(&mut self) -> Result<PhaseWait, LockstepError> {
        drain(&self.ack_event)?;
        while let Some(a) = self.acks.next()? {
            if a.phase == ClockTick::LEAVE {
                // an observer leaves: not waited for from now on (this wait included)
                let (offset, _) = self.range(ClockTick::DONE);
                if let Some(i) = self.cfg.observers.iter().position(|s| s == a.participant()) {
                    self.left |= 1u64 << (offset + i);
                    self.missing &= !self.left;
                }
                continue;
            }
            if a.phase == ClockTick::DONE
                && let Some(i) = self.cfg.observers.iter().position(|s| s == a.participant())
            {
                self.resume[i] = a.resume_cycle;
            }
            if a.header.cycle != self.cycle || a.phase != self.phase {
                continue;
            }
            let (offset, n) = self.range(self.phase);
            let names = self.cfg.phase(self.phase);
            if let Some(i) = names[..n].iter().position(|s| s == a.participant()) {
                self.missing &= !(1u64 << (offset + i));
            }
        }
        if self.missing == 0 {
            return Ok(PhaseWait::Complete);
        }
        if monotonic_ns() >= self.deadline_ns {
            let m = std::mem::take(&mut self.missing);
            for (i, f) in self.faults.iter_mut().enumerate() {
                if m & (1 << i) != 0 {
                    *f += 1;
                }
            }
            return Ok(PhaseWait::TimedOut(m));
        }
        Ok(PhaseWait::Pending)
    }

    /// The names of the participants in `mask` (from [`PhaseWait::TimedOut`]), comma separated.
    pub fn missing(&self, mask: u64) -> String {
        self.all()
            .enumerate()
            .filter(|(i, _)| mask & (1 << i) != 0)
            .map(|(_, n)| n.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Per participant, the cycles it did not acknowledge in time.
    pub fn faults(&self) -> impl Iterator<Item = (&str, u64)> {
        self.all()
            .map(String::as_str)
            .zip(self.faults.iter().copied())
    }

    /// Cycles not acknowledged in time, over every participant.
    pub fn total_faults(&self) -> u64 {
        self.faults.iter().sum()
    }

    fn all(&self) -> impl Iterator<Item = &String> {
        self.cfg
            .bus
            .iter()
            .chain(&self.cfg.cycle)
            .chain(&self.cfg.observers)
    }

    // (offset of the phase's first bit, participants in the phase)
    fn range(&self, phase: u32) -> (usize, usize) {
        let mut offset = 0;
        for p in PHASES {
            let n = self.cfg.phase(p).len();
            if p == phase {
                return (offset, n);
            }
            offset += n;
        }
        (offset, 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_environment_value_parses_round_trips_and_refuses_nonsense() {
        let c = LockstepConfig::parse("wait_ms=20; bus= ;cycle=planner;observers=a,b;supervised=1")
            .expect("ok");
        assert!(c.supervised);
        assert_eq!(c.wait_ns, 20_000_000);
        assert!(c.bus.is_empty());
        assert_eq!(c.observers, ["a", "b"]);
        assert_eq!(LockstepConfig::parse(&c.to_env()).expect("again"), c);
        assert_eq!(
            LockstepConfig::parse("").expect("empty"),
            LockstepConfig::default()
        );
        for (bad, why) in [
            ("wait_ms=0", "1..=60000"),
            ("wait_ms=x", "wait_ms"),
            ("speed=2", "unknown key"),
            ("cycle=planner,planner", "named twice"),
            ("bus", "not key=value"),
        ] {
            let e = LockstepConfig::parse(bad).expect_err(bad).to_string();
            assert!(e.contains(why) && e.contains(LOCKSTEP_ENV), "{bad}: {e}");
        }
    }
}
