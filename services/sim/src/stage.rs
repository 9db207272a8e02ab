//! The sim stage's logic, without processes: [`SimStage`] implements [`CycleStep`] around a
//! [`Sim`]. One step is one exchange request of the ethercat stage (one 1 ms physics step),
//! or a wake without one; the power commands and `SimControl`s of the wake come with its first
//! step. The binary (`src/bin/touchplan-sim.rs`) wires its ports to it
//! ([`crate::ports`]).
//!
//! Per step, in this order (as the stage has always done it): the power commands to the relay,
//! the relay's dead-man check, the controls, the exchange (an answer, the CAN frames, the drive
//! guard every [`GUARD_PERIOD`] exchanges and at every violation), the idle check (no exchange
//! for [`IDLE_NS`]: Ready again, on a timer step), and the relay state when it changed or
//! every `power.publish_period_ms`.

use crate::{CanBurst, Sim};
use touchplan_ipc::{
    DriveGuard, PowerCommand, ProcessDataIn, ProcessDataOut, RelayState, SimControl, StageState,
};
use touchplan_runtime::cycle::{CycleStep, CycleTime};

/// The drive guard is published every this many exchanges (and at every violation).
pub const GUARD_PERIOD: u64 = 10;

/// No exchange for this long: the stage reports Ready instead of Running.
pub const IDLE_NS: u64 = 100_000_000;

/// Power commands one step takes (the subscriber's buffer).
pub const MAX_POWER_COMMANDS: usize = 16;

/// `SimControl`s one step takes (the subscriber's buffer).
pub const MAX_CONTROLS: usize = 32;

/// What one sim step reads.
#[derive(Clone, Copy, Debug, Default)]
pub struct SimInputs {
    /// The supervisor's power commands (trusted), oldest first; `count` of them are valid.
    pub power: [PowerCommand; MAX_POWER_COMMANDS],
    /// Valid entries of `power`.
    pub power_count: usize,
    /// `SimControl` commands, oldest first.
    pub controls: [SimControl; MAX_CONTROLS],
    /// Valid entries of `controls`.
    pub control_count: usize,
    /// The ethercat stage's request; `None`: a wake without one.
    pub exchange: Option<ProcessDataOut>,
    /// The stage's 1 ms timer woke it (the idle check).
    pub timer: bool,
    /// The host's time for the power relay's dead-man (CLOCK_MONOTONIC ns: the supervisor's
    /// refreshes are stamped on it); 0: the step's own time (real time, the in-process runs).
    /// In lockstep the step's time is the tick's virtual time, the relay's stays the host's.
    pub relay_ns: u64,
}

impl SimInputs {
    /// Adds a power command (dropped when full: the subscriber holds no more either).
    pub fn push_power(&mut self, cmd: &PowerCommand) {
        if self.power_count < MAX_POWER_COMMANDS {
            self.power[self.power_count] = *cmd;
            self.power_count += 1;
        }
    }

    /// Adds a control.
    pub fn push_control(&mut self, c: &SimControl) {
        if self.control_count < MAX_CONTROLS {
            self.controls[self.control_count] = *c;
            self.control_count += 1;
        }
    }

    /// Empties the commands (the exchange and the timer flag stay).
    pub fn clear_commands(&mut self) {
        self.power_count = 0;
        self.control_count = 0;
    }
}

/// What one sim step writes.
#[derive(Clone, Copy, Debug, Default)]
pub struct SimOutputs {
    /// The answer to the exchange (`None`: none asked, or the exchange is lost on purpose).
    pub answer: Option<ProcessDataIn>,
    /// The tactile modules' CAN frames of this exchange.
    pub frames: CanBurst,
    /// The drive guard to publish.
    pub guard: Option<DriveGuard>,
    /// The relay state to publish.
    pub relay: Option<RelayState>,
    /// The relay changed this step (to log).
    pub relay_changed: bool,
    /// The stage's state changed (Running: exchanges arrive; Ready: none for [`IDLE_NS`]).
    pub state: Option<StageState>,
}

/// The simulator and the stage's bookkeeping.
pub struct SimStage {
    sim: Sim,
    publish_period_ns: u64,
    last_relay_publish: u64,
    last_exchange: u64,
    bad_controls: u64,
    running: bool,
}

impl SimStage {
    /// The stage around `sim`, its relay state published every `publish_period_ns` at least.
    pub fn new(sim: Sim, publish_period_ns: u64) -> Self {
        Self {
            sim,
            publish_period_ns,
            last_relay_publish: 0,
            last_exchange: 0,
            bad_controls: 0,
            running: false,
        }
    }

    /// The simulator.
    pub fn sim(&self) -> &Sim {
        &self.sim
    }

    /// `SimControl` commands refused so far.
    pub fn bad_controls(&self) -> u64 {
        self.bad_controls
    }

    /// The relay's state now (sent once before Ready).
    pub fn relay_state(&self) -> RelayState {
        self.sim.relay_state()
    }
}

impl CycleStep for SimStage {
    type Inputs = SimInputs;
    type Outputs = SimOutputs;

    fn step(&mut self, now: CycleTime, inputs: &SimInputs, out: &mut SimOutputs) {
        let now = now.t_ns;
        let relay_now = if inputs.relay_ns != 0 {
            inputs.relay_ns
        } else {
            now
        };
        self.sim.set_relay_time(relay_now);
        *out = SimOutputs::default();
        let mut relay_changed = false;
        // The relay listens to the supervisor's instance only (the runner's trusted reads).
        for cmd in &inputs.power[..inputs.power_count.min(MAX_POWER_COMMANDS)] {
            relay_changed |= self.sim.power_command(cmd, relay_now);
        }
        relay_changed |= self.sim.poll_relay(relay_now);
        for c in &inputs.controls[..inputs.control_count.min(MAX_CONTROLS)] {
            if self.sim.control(c).is_err() {
                self.bad_controls += 1;
            }
        }
        if let Some(request) = &inputs.exchange {
            let was_powered = self.sim.powered();
            let violations = self.sim.guard().violations();
            let (answer, frames) = self.sim.exchange(request, now);
            relay_changed |= was_powered != self.sim.powered();
            out.answer = answer;
            out.frames = frames;
            let g = self.sim.guard();
            if g.violations() != violations || g.exchanges.is_multiple_of(GUARD_PERIOD) {
                out.guard = Some(*g);
            }
            self.last_exchange = now;
            if !self.running {
                self.running = true;
                out.state = Some(StageState::Running);
            }
        }
        if inputs.timer && self.running && now.saturating_sub(self.last_exchange) > IDLE_NS {
            self.running = false;
            out.state = Some(StageState::Ready);
        }
        if relay_changed
            || relay_now.saturating_sub(self.last_relay_publish) >= self.publish_period_ns
        {
            out.relay = Some(self.sim.relay_state());
            self.last_relay_publish = relay_now;
        }
        out.relay_changed = relay_changed;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SimConfig;
    use std::path::Path;

    const MS: u64 = 1_000_000;

    fn stage() -> SimStage {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let cfg =
            SimConfig::load_with_base(root.join("config/sim/default.toml"), &root).expect("config");
        SimStage::new(Sim::new(&cfg, 7).expect("sim"), 100 * MS)
    }

    fn request(k: u64) -> ProcessDataOut {
        let mut out = ProcessDataOut {
            count: 9,
            ..Default::default()
        };
        out.header.cycle = k;
        out
    }

    #[test]
    fn an_exchange_is_answered_with_its_cycle_and_the_first_carries_a_reading() {
        let mut s = stage();
        let mut out = SimOutputs::default();
        let inputs = SimInputs {
            exchange: Some(request(1)),
            ..Default::default()
        };
        s.step(CycleTime::new(1, MS), &inputs, &mut out);
        let answer = out.answer.expect("answered");
        assert_eq!(answer.header.cycle, 1);
        assert_eq!(answer.working_counter, 27, "9 drives, 3 each");
        assert_eq!(out.frames.frames().len(), 2);
        assert_eq!(out.state, Some(StageState::Running));
        assert!(
            out.relay.is_none(),
            "unchanged, and the period (100 ms) not over"
        );
        assert_eq!(s.sim().exchanges(), 1);
    }

    #[test]
    fn the_guard_every_tenth_exchange_idle_after_100_ms_and_the_relay_on_its_period() {
        let mut s = stage();
        let mut out = SimOutputs::default();
        let mut guards = 0;
        let mut relays = 0;
        for k in 1..=30 {
            let inputs = SimInputs {
                exchange: Some(request(k)),
                ..Default::default()
            };
            s.step(CycleTime::new(k, k * MS), &inputs, &mut out);
            guards += usize::from(out.guard.is_some());
            relays += usize::from(out.relay.is_some());
            assert!(k == 1 || out.state.is_none(), "Running once");
        }
        assert_eq!(guards, 3);
        assert_eq!(relays, 0, "unchanged, the period (100 ms) not over");
        // a timer wake 100 ms after the last exchange: still running; just after: Ready
        let timer = SimInputs {
            timer: true,
            ..Default::default()
        };
        s.step(CycleTime::new(0, 130 * MS), &timer, &mut out);
        assert_eq!(out.state, None);
        assert!(out.relay.is_some(), "the period elapsed");
        s.step(CycleTime::new(0, 130 * MS + 1), &timer, &mut out);
        assert_eq!(out.state, Some(StageState::Ready));
        assert!(out.answer.is_none() && out.frames.is_empty());
    }

    #[test]
    fn bad_controls_are_counted_and_change_nothing() {
        let mut s = stage();
        let mut out = SimOutputs::default();
        let mut inputs = SimInputs::default();
        inputs.push_control(&SimControl {
            op: SimControl::COVER_FORCE,
            target: 99,
            ..Default::default()
        });
        s.step(CycleTime::new(0, MS), &inputs, &mut out);
        assert_eq!(s.bad_controls(), 1);
        inputs.clear_commands();
        s.step(CycleTime::new(0, 2 * MS), &inputs, &mut out);
        assert_eq!(s.bad_controls(), 1, "taken once");
    }
}
