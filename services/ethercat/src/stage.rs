//! The cycle master's logic per tick: [`EthercatStage`], two halves around the bus exchange.
//!
//! The ethercat stage is read -> update -> write around hardware (ros2_control's shape): its
//! tick k is
//!
//! 1. [`EthercatStage::prepare`]: the planner's command of cycle k-1 (or a hold, a ramp, a
//!    disabled drive) -> the drives' outputs of tick k;
//! 2. the bus exchange: hardware, not logic (the [`crate::backend`], in the stage's ports);
//! 3. [`EthercatStage::step`] ([`CycleStep`]): the drives' answer -> `JointState` k, the
//!    heartbeat's error code and state, and whether the cycle missed.
//!
//! Power commands are events between ticks ([`EthercatStage::power_command`]): after a bus loss
//! the drives stay disabled until an explicit power-on, a `power/command` cut followed by an
//! energize (the supervisor's `touchplan power on`), seen after the loss.
//!
//! Like every [`CycleStep`], no clock and no iceoryx2 inside: the lockstep experiment drives
//! the same two halves with the simulator in between, the stage binary with its backend
//! ([`crate::ports`]).
//!
//! ```
//! use touchplan_drive::{AxisOutputs, OperatingMode, Scaling};
//! use touchplan_ethercat::cycle::{CycleConfig, ExchangeStatus};
//! use touchplan_ethercat::limits::JointLimits;
//! use touchplan_ethercat::stage::{BusReading, EthercatOutputs, EthercatStage};
//! use touchplan_runtime::cycle::{CycleStep, CycleTime};
//! use touchplan_ipc::{MAX_JOINTS, StageState};
//!
//! // one drive in cyclic synchronous velocity
//! let limits = JointLimits { lower: -1.0, upper: 1.0, max_velocity: 2.0 };
//! let cfg = CycleConfig {
//!     mode: OperatingMode::Csv,
//!     dt: 0.001,
//!     miss_limit: 3,
//!     bus_lost_ns: 100_000_000,
//!     hold_ramp_s: 0.1,
//!     fault_reset_retries: 3,
//!     limits: vec![limits],
//!     scaling: vec![Scaling::new(1e5, 1, 0.0)],
//!     torque: vec![None],
//! };
//! let mut ecat = EthercatStage::new(&cfg).unwrap();
//! let mut outputs = [AxisOutputs::default(); MAX_JOINTS];
//! let now = CycleTime::of_cycle(1, 1_000_000);
//! ecat.prepare(now, None, 0, &mut outputs);
//! // ... the bus exchanges `outputs[..1]` and answers ...
//! let reading = BusReading {
//!     status: ExchangeStatus::good(true),
//!     ..Default::default()
//! };
//! let mut out = EthercatOutputs::default();
//! ecat.step(now, &reading, &mut out);
//! assert_eq!(out.joint_state.header.cycle, 1);
//! assert_ne!(out.state, StageState::Fault);
//! ```

use crate::cycle::{Cycle, CycleConfig, CycleError, ExchangeStatus};
use crate::errors;
use touchplan_drive::{AxisInputs, AxisOutputs};
use touchplan_ipc::{JointCommand, JointState, MAX_JOINTS, PowerCommand, StageState};
use touchplan_runtime::cycle::{CycleStep, CycleTime};

/// The explicit power-on after a bus loss: a cut, then an energize, on `power/command`.
#[derive(Debug, Default)]
struct PowerWatch {
    saw_cut: bool,
    was_inhibited: bool,
}

impl PowerWatch {
    /// Feeds one `PowerCommand`; true when the drives may be enabled again.
    fn feed(&mut self, energize: bool, inhibited: bool) -> bool {
        if inhibited && !self.was_inhibited {
            self.saw_cut = false; // only commands after the loss count
        }
        self.was_inhibited = inhibited;
        if !inhibited {
            return false;
        }
        if !energize {
            self.saw_cut = true;
            false
        } else {
            self.saw_cut
        }
    }
}

/// The drives' answer to one exchange (the input of [`EthercatStage::step`]).
#[derive(Clone, Copy, Debug)]
pub struct BusReading {
    /// One per drive, bus order (valid in `[..len]` when `status.working_counter_ok`).
    pub inputs: [AxisInputs; MAX_JOINTS],
    /// The exchange's status.
    pub status: ExchangeStatus,
    /// The backend's part of the heartbeat's error code ([`crate::backend::Backend::error_code`]).
    pub backend_code: u32,
}

impl Default for BusReading {
    fn default() -> Self {
        Self {
            inputs: [AxisInputs::default(); MAX_JOINTS],
            status: ExchangeStatus::default(),
            backend_code: 0,
        }
    }
}

/// What one tick produces.
#[derive(Clone, Copy, Debug)]
pub struct EthercatOutputs {
    /// `JointState` k (`seq`, `t_produced_ns` are the publisher's).
    pub joint_state: JointState,
    /// The heartbeat's error code ([`crate::errors`], or a drive's CiA 402 error code).
    pub error_code: u32,
    /// The heartbeat's state this tick implies.
    pub state: StageState,
    /// This tick missed: its deadline (beyond ticks the timer already counted) or the exchange.
    pub missed: bool,
    /// Why the stage is in `state`, in words (empty when nothing is wrong).
    pub why: &'static str,
}

impl Default for EthercatOutputs {
    fn default() -> Self {
        Self {
            joint_state: JointState::default(),
            error_code: 0,
            state: StageState::Starting,
            missed: false,
            why: "",
        }
    }
}

/// The cycle master's logic (see the module docs).
#[derive(Debug)]
pub struct EthercatStage {
    cycle: Cycle,
    watch: PowerWatch,
    /// The deadline-miss count after `prepare` (with the timer's missed ticks).
    misses_expected: u64,
}

impl EthercatStage {
    /// A stage for the drives of `cfg`.
    pub fn new(cfg: &CycleConfig) -> Result<Self, CycleError> {
        Ok(Self {
            cycle: Cycle::new(cfg)?,
            watch: PowerWatch::default(),
            misses_expected: 0,
        })
    }

    /// The cycle it runs (counters, drive states, for logs and tests).
    pub fn cycle(&self) -> &Cycle {
        &self.cycle
    }

    /// The number of drives.
    pub fn len(&self) -> usize {
        self.cycle.len()
    }

    /// No drives (never: a configuration has at least one).
    pub fn is_empty(&self) -> bool {
        self.cycle.is_empty()
    }

    /// One power command (between ticks). True when it permitted the drives to enable again
    /// after a bus loss (the runner says so in the log).
    pub fn power_command(&mut self, p: &PowerCommand) -> bool {
        let permit = self
            .watch
            .feed(p.energize != 0, self.cycle.enable_inhibited());
        if permit {
            self.cycle.permit_enable();
        }
        permit
    }

    /// The first half of tick `now.cycle`: the newest command (the planner's of cycle k-1; any
    /// other is a hold) -> the drives' outputs in `out[..len()]`. `missed_ticks`: ticks the
    /// timer skipped before this one (counted as deadline misses and overruns).
    pub fn prepare(
        &mut self,
        now: CycleTime,
        command: Option<&JointCommand>,
        missed_ticks: u64,
        out: &mut [AxisOutputs],
    ) {
        if missed_ticks > 0 {
            self.cycle.add_overruns(missed_ticks);
        }
        // (the binary compared against this count plus the skipped ticks a second time, so a
        // tick after skipped ones never counted its own miss)
        self.misses_expected = self.cycle.counters().deadline_misses;
        self.cycle.prepare(now.cycle, command, out);
    }

    /// Why the stage is in its state, in words, from the joint state's flags and the error code.
    pub fn why(flags: u32, code: u32) -> &'static str {
        use touchplan_ipc::JointState as J;
        if flags & J::BUS_LOST != 0 {
            "the bus is lost"
        } else if flags & J::ENABLE_INHIBITED != 0 {
            "drives held disabled after a bus loss until power is commanded on"
        } else if flags & J::FAULT != 0 {
            "a drive reports a fault"
        } else if flags & J::INPUTS_STALE != 0 {
            "the bus exchange failed (inputs stale)"
        } else if flags & J::HOLDING != 0 {
            "joint commands late: holding"
        } else if code != 0 {
            "error code set"
        } else {
            ""
        }
    }

    fn error_code(&self, backend_code: u32) -> u32 {
        let c = &self.cycle;
        if c.bus_lost() {
            match backend_code {
                0 => errors::BUS_LOST,
                code => code,
            }
        } else if c.enable_inhibited() {
            errors::ENABLE_INHIBITED
        } else if c.any_fault() {
            (c.inputs().iter())
                .map(|d| u32::from(d.error_code))
                .find(|code| *code != 0)
                .unwrap_or(0)
        } else {
            backend_code
        }
    }
}

impl CycleStep for EthercatStage {
    type Inputs = BusReading;
    type Outputs = EthercatOutputs;

    /// The second half of tick `now.cycle` (after [`EthercatStage::prepare`] and the exchange).
    fn step(&mut self, now: CycleTime, bus: &BusReading, out: &mut EthercatOutputs) {
        let n = self.cycle.len();
        let js = self
            .cycle
            .finish(now.cycle, now.t_ns, &bus.inputs[..n], bus.status);
        let code = self.error_code(bus.backend_code);
        *out = EthercatOutputs {
            joint_state: js,
            error_code: code,
            state: self.cycle.stage_state(),
            missed: self.cycle.counters().deadline_misses > self.misses_expected
                || !bus.status.working_counter_ok,
            why: Self::why(js.flags, code),
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::limits::JointLimits;
    use touchplan_drive::{OperatingMode, Scaling};

    fn config(n: usize) -> CycleConfig {
        CycleConfig {
            mode: OperatingMode::Csv,
            dt: 0.001,
            miss_limit: 3,
            bus_lost_ns: 100_000_000,
            hold_ramp_s: 0.1,
            fault_reset_retries: 3,
            limits: vec![
                JointLimits {
                    lower: -1.0,
                    upper: 1.0,
                    max_velocity: 2.0,
                };
                n
            ],
            scaling: vec![Scaling::new(1e5, 1, 0.0); n],
            torque: vec![None; n],
        }
    }

    #[test]
    fn power_on_needs_a_cut_then_an_energize_after_the_loss() {
        let mut w = PowerWatch::default();
        assert!(!w.feed(true, false), "no inhibit, nothing to permit");
        assert!(!w.feed(false, false));
        // a cut before the loss does not count
        assert!(!w.feed(true, true), "energize without a cut after the loss");
        assert!(!w.feed(false, true));
        assert!(w.feed(true, true));
    }

    #[test]
    fn a_failed_exchange_is_a_missed_tick_with_stale_inputs() {
        let mut ecat = EthercatStage::new(&config(2)).expect("stage");
        let mut outputs = [AxisOutputs::default(); MAX_JOINTS];
        let mut out = EthercatOutputs::default();
        let good = BusReading {
            status: ExchangeStatus::good(true),
            ..Default::default()
        };
        for k in 1..=3 {
            let now = CycleTime::of_cycle(k, 1_000_000);
            ecat.prepare(now, None, 0, &mut outputs);
            ecat.step(now, &good, &mut out);
            assert!(!out.missed, "cycle {k}");
        }
        let now = CycleTime::of_cycle(4, 1_000_000);
        ecat.prepare(now, None, 0, &mut outputs);
        ecat.step(now, &BusReading::default(), &mut out);
        assert!(out.missed);
        assert_ne!(out.joint_state.flags & JointState::INPUTS_STALE, 0);
        assert_eq!(out.why, "the bus exchange failed (inputs stale)");
    }

    #[test]
    fn skipped_ticks_count_as_overruns_not_as_this_ticks_miss() {
        let mut ecat = EthercatStage::new(&config(1)).expect("stage");
        let mut outputs = [AxisOutputs::default(); MAX_JOINTS];
        let mut out = EthercatOutputs::default();
        let good = BusReading {
            status: ExchangeStatus::good(true),
            ..Default::default()
        };
        let now = CycleTime::of_cycle(5, 1_000_000);
        ecat.prepare(now, None, 3, &mut outputs);
        ecat.step(now, &good, &mut out);
        assert_eq!(ecat.cycle().counters().overruns, 3);
        assert!(!out.missed);
    }
}
