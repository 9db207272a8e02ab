//! One 1 kHz cycle of the stage, as a pure struct: no processes, no bus, no allocation.
//!
//! At tick k the stage calls [`Cycle::prepare`] with the newest `JointCommand` (if any), which
//! produces the drive outputs; the backend exchanges them; [`Cycle::finish`] turns the drive
//! inputs into `JointState` k. In detail:
//!
//! 1. **CiA 402**: each drive's state machine ([`crate::cia402`]) reads the statusword of the
//!    last good exchange and yields the controlword.
//! 2. **Deadline**: a command is *fresh* when `header.cycle == k - 1` (DESIGN.md: the planner's
//!    command k is applied at tick k+1), `count` equals the number of drives, `mode` is known
//!    and every value used is finite. Anything else (none, late, early, malformed, non-finite)
//!    is a deadline miss. A non-finite or malformed command also sets `CLAMPED` and is counted in
//!    [`Counters::rejected`]: it is never applied, not even partly.
//! 3. **Hold**: for the first `miss_limit - 1` misses in a row the last applied velocity is kept
//!    (zero-order hold). At `miss_limit` misses in a row the stage ramps every joint linearly
//!    from its last applied velocity to zero within `hold_ramp_s` (all joints reach zero
//!    together) and reports `HOLDING` (stage state Degraded). Misses are not counted before
//!    the first fresh command ever (the stage is Ready, waiting for a planner, holding zero).
//! 4. **Recovery**: the first fresh command after a hold is not applied with a jump: until the
//!    applied velocity has caught up with the commanded one, the change per cycle is limited to
//!    `max_velocity / hold_ramp_s * dt` per joint (the hold ramp's own slope at full speed).
//!    Afterwards commands are applied directly (the planner's continuity).
//! 5. **Limits**: the velocity is clamped to the joint's `max_velocity`, and motion that would
//!    leave `[lower, upper]` within this cycle is cut so the position reference stays inside
//!    (motion back into the range is allowed). Every clamp sets `CLAMPED` and is counted.
//! 6. **Mode**: CSV sends the target velocity (and the actual position as target position);
//!    CSP integrates the velocity into the target position (`p += v dt`); a POSITION-mode
//!    command in CSP becomes the velocity `(p_cmd - p) / dt`, then goes through the same limits.
//!    A drive that is not in Operation enabled gets velocity 0 and its actual position as
//!    target, so enabling it never jumps.
//! 7. **Scaling** ([`touchplan_drive::scaling`]) to counts, rounded and saturated.
//!
//! 8. **CST**: in cyclic synchronous torque the velocity after the limits is the set point of
//!    the stage's velocity loop, `torque = clamp(gain * (v - v_actual), +-max)` per drive
//!    (`[drive.torque]`), sent as 0x6071.
//!
//! A bad exchange (`working_counter_ok == false`) keeps the last good inputs, sets
//! [`INPUTS_STALE`] in `JointState::flags` and counts a bus miss; `miss_limit` in a row make
//! the stage Degraded. No good exchange for `bus_lost_ns` (a time, not a count of exchanges:
//! the drives' watchdog by default) is the bus lost: a Fault, [`BUS_LOST`] in the flags, every
//! drive state Unknown (the drives have stopped on their own by then; the supervisor cuts
//! power). A bus lost also latches [`ENABLE_INHIBITED`]: when the bus is back the drives are
//! held disabled (target Switch on disabled, no fault reset) until [`Cycle::permit_enable`]
//! (the stage calls it on an explicit power-on), never by themselves.

use crate::cia402::{Cia402, Target};
use crate::config::EthercatConfig;
use crate::limits::JointLimits;
use touchplan_drive::table::TorqueLoop;
use touchplan_drive::{AxisInputs, AxisOutputs};
use touchplan_drive::{DriveState, OperatingMode, Scaling};
use touchplan_ipc::{JointCommand, JointState, MAX_JOINTS, StageState};

/// `JointState::flags`: the exchange of this cycle failed (bad working counter or no answer);
/// positions and velocities are the last good ones (the contract's bit, re-exported).
pub const INPUTS_STALE: u32 = touchplan_ipc::JointState::INPUTS_STALE;

/// `JointState::flags`: the bus is lost (the contract's bit, re-exported).
pub const BUS_LOST: u32 = touchplan_ipc::JointState::BUS_LOST;

/// `JointState::flags`: the drives are held disabled after a bus loss until an explicit
/// power-on ([`Cycle::permit_enable`]) (the contract's bit, re-exported).
pub const ENABLE_INHIBITED: u32 = touchplan_ipc::JointState::ENABLE_INHIBITED;

/// What the bus exchange reported.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ExchangeStatus {
    /// The working counter matched: the inputs are fresh and the outputs arrived.
    pub working_counter_ok: bool,
    /// The drives have power (relay energized).
    pub powered: bool,
}

impl ExchangeStatus {
    /// A good exchange.
    pub fn good(powered: bool) -> Self {
        Self {
            working_counter_ok: true,
            powered,
        }
    }
}

/// The static parameters of a [`Cycle`].
#[derive(Debug, Clone, PartialEq)]
pub struct CycleConfig {
    /// Drive operating mode.
    pub mode: OperatingMode,
    /// Cycle period (s).
    pub dt: f64,
    /// Misses in a row before the hold ramp.
    pub miss_limit: u32,
    /// Time without a good exchange after which the bus is lost and the stage reports Fault:
    /// the drives' process-data watchdog has expired by then (they stopped on their own) and
    /// their state is unknown, so the supervisor must cut power (ns). 0 = never.
    pub bus_lost_ns: u64,
    /// Ramp to zero within this time (s).
    pub hold_ramp_s: f64,
    /// Fault-reset attempts per drive.
    pub fault_reset_retries: u32,
    /// Per drive (bus order): the joint's limits.
    pub limits: Vec<JointLimits>,
    /// Per drive (bus order): the scaling.
    pub scaling: Vec<Scaling>,
    /// Per drive (bus order): the velocity loop in CST (required there).
    pub torque: Vec<Option<TorqueLoop>>,
}

impl CycleConfig {
    /// From the stage configuration and the joint limits of the robot model (bus order).
    pub fn from_config(cfg: &EthercatConfig, limits: &[JointLimits]) -> Self {
        Self {
            mode: cfg.mode,
            dt: cfg.period_s(),
            miss_limit: cfg.miss_limit,
            bus_lost_ns: cfg.bus_lost_ns(),
            hold_ramp_s: cfg.hold_ramp_s,
            fault_reset_retries: cfg.fault_reset_retries,
            limits: limits.to_vec(),
            scaling: cfg.drives.iter().map(|d| d.scaling()).collect(),
            torque: cfg.drives.iter().map(|d| d.torque).collect(),
        }
    }
}

/// How the cycle is following the planner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Following {
    /// No fresh command yet since start: zero velocity, waiting.
    Waiting,
    /// Applying fresh commands.
    Following,
    /// Missing commands, fewer than `miss_limit` in a row: zero-order hold.
    Missing,
    /// `miss_limit` misses in a row: ramping to / holding zero velocity.
    Holding,
}

/// Counters since start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Command deadline misses (after the first fresh command) plus timer overruns.
    pub deadline_misses: u64,
    /// Timer overruns (ticks the stage woke too late for), included in `deadline_misses`.
    pub overruns: u64,
    /// Commands rejected: non-finite values, wrong count or mode (also deadline misses).
    pub rejected: u64,
    /// Cycles in which a value was clamped to the limits.
    pub clamped_cycles: u64,
    /// Exchanges with a bad working counter or no answer.
    pub bus_misses: u64,
    /// Times the bus was lost.
    pub bus_lost: u64,
    /// Holds entered.
    pub holds: u64,
}

/// The cycle master's state: see the module docs.
#[derive(Debug, Clone)]
pub struct Cycle {
    n: usize,
    mode: OperatingMode,
    dt: f64,
    miss_limit: u32,
    bus_lost_ns: u64,
    hold_ramp_s: f64,
    limits: [JointLimits; MAX_JOINTS],
    scaling: [Scaling; MAX_JOINTS],
    torque: [Option<TorqueLoop>; MAX_JOINTS],
    sm: [Cia402; MAX_JOINTS],
    /// The last good inputs.
    inputs: [AxisInputs; MAX_JOINTS],
    applied: [f64; MAX_JOINTS],
    ramp_step: [f64; MAX_JOINTS],
    target_pos: [f64; MAX_JOINTS],
    following: Following,
    recovering: bool,
    consecutive: u32,
    bus_consecutive: u32,
    clamped: bool,
    rejected_now: bool,
    cmd_cycle: u64,
    cmd_t_ns: u64,
    counters: Counters,
    transitions: [Option<(DriveState, DriveState)>; MAX_JOINTS],
    latched: [bool; MAX_JOINTS],
    powered: bool,
    /// Time of the last good exchange (0: no exchange yet).
    last_good_ns: u64,
    lost: bool,
    inhibited: bool,
}

const NO_LIMITS: JointLimits = JointLimits {
    lower: f64::NEG_INFINITY,
    upper: f64::INFINITY,
    max_velocity: 0.0,
};

/// Errors building a [`Cycle`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CycleError {
    /// Wrong number of drives.
    #[error("{0} drives: need 1..={MAX_JOINTS}, with as many limits as scalings")]
    DriveCount(usize),
    /// A parameter is out of range.
    #[error("invalid cycle parameter {0}")]
    Parameter(&'static str),
}

impl Cycle {
    /// A cycle for `cfg.limits.len()` drives, target Enabled.
    pub fn new(cfg: &CycleConfig) -> Result<Self, CycleError> {
        let n = cfg.limits.len();
        if n == 0 || n > MAX_JOINTS || cfg.scaling.len() != n {
            return Err(CycleError::DriveCount(n));
        }
        if !(cfg.dt.is_finite() && cfg.dt > 0.0) {
            return Err(CycleError::Parameter("dt"));
        }
        if !(cfg.hold_ramp_s.is_finite() && cfg.hold_ramp_s > 0.0) {
            return Err(CycleError::Parameter("hold_ramp_s"));
        }
        if cfg.miss_limit == 0 {
            return Err(CycleError::Parameter("miss_limit"));
        }
        if cfg.mode == OperatingMode::Cst
            && (cfg.torque.len() != n || cfg.torque.iter().any(Option::is_none))
        {
            return Err(CycleError::Parameter(
                "torque (every drive needs [drive.torque] in cst)",
            ));
        }
        if cfg
            .limits
            .iter()
            // A NaN bound is refused too (`lower > upper` is false for NaN; it would panic in
            // `clamp` in CSP).
            .any(|l| {
                !(l.max_velocity.is_finite() && l.max_velocity > 0.0)
                    || l.lower.is_nan()
                    || l.upper.is_nan()
                    || l.lower > l.upper
            })
        {
            return Err(CycleError::Parameter("limits"));
        }
        let mut limits = [NO_LIMITS; MAX_JOINTS];
        limits[..n].copy_from_slice(&cfg.limits);
        let mut scaling = [Scaling::default(); MAX_JOINTS];
        scaling[..n].copy_from_slice(&cfg.scaling);
        let mut torque = [None; MAX_JOINTS];
        for (t, c) in torque.iter_mut().zip(&cfg.torque) {
            *t = *c;
        }
        let mut sm = [Cia402::new(cfg.fault_reset_retries); MAX_JOINTS];
        for s in &mut sm[..n] {
            s.set_target(Target::Enabled);
        }
        Ok(Self {
            n,
            mode: cfg.mode,
            dt: cfg.dt,
            miss_limit: cfg.miss_limit,
            bus_lost_ns: cfg.bus_lost_ns,
            hold_ramp_s: cfg.hold_ramp_s,
            limits,
            scaling,
            torque,
            sm,
            inputs: [AxisInputs::default(); MAX_JOINTS],
            applied: [0.0; MAX_JOINTS],
            ramp_step: [0.0; MAX_JOINTS],
            target_pos: [0.0; MAX_JOINTS],
            following: Following::Waiting,
            recovering: false,
            consecutive: 0,
            bus_consecutive: 0,
            clamped: false,
            rejected_now: false,
            cmd_cycle: 0,
            cmd_t_ns: 0,
            counters: Counters::default(),
            transitions: [None; MAX_JOINTS],
            latched: [false; MAX_JOINTS],
            powered: false,
            last_good_ns: 0,
            lost: false,
            inhibited: false,
        })
    }

    /// Number of drives.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Always false (a cycle has at least one drive).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Sets every drive's CiA 402 target (default Enabled).
    pub fn set_target(&mut self, target: Target) {
        for s in &mut self.sm[..self.n] {
            s.set_target(target);
        }
    }

    /// Re-arms the fault-reset attempts of every drive.
    pub fn rearm_fault_resets(&mut self) {
        for s in &mut self.sm[..self.n] {
            s.rearm();
        }
    }

    /// Counts timer overruns as deadline misses.
    pub fn add_overruns(&mut self, n: u64) {
        self.counters.overruns += n;
        self.counters.deadline_misses += n;
    }

    /// The counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// How the cycle follows the planner.
    pub fn following(&self) -> Following {
        self.following
    }

    /// The velocities applied in the last [`Cycle::prepare`] (SI), per drive.
    pub fn applied_velocity(&self) -> &[f64] {
        &self.applied[..self.n]
    }

    /// The CiA 402 state of each drive, from the last good inputs; Unknown while the bus is
    /// lost.
    pub fn drive_state(&self, i: usize) -> DriveState {
        if self.lost {
            DriveState::Unknown
        } else {
            self.sm[i].state()
        }
    }

    /// Lets the drives be enabled again after a bus loss (an explicit power-on): target
    /// Operation enabled, fault resets re-armed.
    pub fn permit_enable(&mut self) {
        self.inhibited = false;
        self.set_target(Target::Enabled);
        self.rearm_fault_resets();
    }

    /// The drives are held disabled (after a bus loss, until [`Cycle::permit_enable`]).
    pub fn enable_inhibited(&self) -> bool {
        self.inhibited
    }

    /// The state transition drive `i` made in the last `prepare`, if any.
    pub fn transition(&self, i: usize) -> Option<(DriveState, DriveState)> {
        self.transitions[i]
    }

    /// Whether drive `i` used up its fault resets.
    pub fn fault_latched(&self, i: usize) -> bool {
        self.latched[i]
    }

    /// The last good inputs of the drives.
    pub fn inputs(&self) -> &[AxisInputs] {
        &self.inputs[..self.n]
    }

    /// All drives in Operation enabled.
    pub fn all_enabled(&self) -> bool {
        self.sm[..self.n]
            .iter()
            .all(|s| s.state() == DriveState::OperationEnabled)
    }

    /// No good exchange for `bus_lost_ns` (see [`CycleConfig::bus_lost_ns`]).
    pub fn bus_lost(&self) -> bool {
        self.lost
    }

    /// Some drive in Fault or Fault reaction active (as last seen; not while the bus is lost).
    pub fn any_fault(&self) -> bool {
        !self.lost && self.sm[..self.n].iter().any(|s| s.state().is_fault())
    }

    /// The heartbeat state this cycle implies: Fault (a drive fault, or the bus lost for
    /// `bus_lost_ns`: longer than the drives' watchdog), Degraded (holding after commands
    /// stopped, `miss_limit` bad exchanges in a row, or the drives held disabled after a bus
    /// loss: then also when a drive reports the fault it took on its watchdog meanwhile, which
    /// the explicit power-on resets; `JointState` still flags it), Running (following), Ready
    /// (the clock runs, no planner yet).
    pub fn stage_state(&self) -> StageState {
        if self.bus_lost() || (self.any_fault() && !self.inhibited) {
            StageState::Fault
        } else if self.following == Following::Holding
            || self.bus_consecutive >= self.miss_limit
            || self.inhibited
        {
            StageState::Degraded
        } else if self.following == Following::Waiting {
            StageState::Ready
        } else {
            StageState::Running
        }
    }

    fn fresh<'a>(&self, k: u64, cmd: Option<&'a JointCommand>) -> (Option<&'a JointCommand>, bool) {
        let Some(c) = cmd else {
            return (None, false);
        };
        let n = self.n;
        let valid = c.count as usize == n
            && match (c.mode, self.mode) {
                (JointCommand::VELOCITY, _)
                | (JointCommand::POSITION, OperatingMode::Csv | OperatingMode::Cst) => {
                    c.velocity[..n].iter().all(|v| v.is_finite())
                }
                (JointCommand::POSITION, OperatingMode::Csp) => c.position[..n]
                    .iter()
                    .chain(&c.velocity[..n])
                    .all(|v| v.is_finite()),
                _ => false,
            };
        if !valid {
            return (None, true);
        }
        if k == 0 || c.header.cycle != k - 1 {
            return (None, false);
        }
        (Some(c), false)
    }

    /// Computes the outputs of tick `k` from the newest command (see the module docs) into
    /// `out[..len()]`. Allocates nothing.
    pub fn prepare(&mut self, k: u64, cmd: Option<&JointCommand>, out: &mut [AxisOutputs]) {
        let n = self.n;
        self.clamped = false;
        self.cmd_cycle = 0;
        self.cmd_t_ns = 0;
        let (fresh, rejected) = self.fresh(k, cmd);
        self.rejected_now = rejected;
        if rejected {
            self.counters.rejected += 1;
            self.clamped = true;
        }
        // -- deadline and hold
        let mut desired = [0.0; MAX_JOINTS];
        match fresh {
            Some(c) => {
                if self.following == Following::Holding {
                    self.recovering = true;
                }
                self.following = Following::Following;
                self.consecutive = 0;
                self.cmd_cycle = c.header.cycle;
                self.cmd_t_ns = c.header.t_produced_ns;
                let position_cmd =
                    c.mode == JointCommand::POSITION && self.mode == OperatingMode::Csp;
                for (i, d) in desired[..n].iter_mut().enumerate() {
                    *d = if position_cmd {
                        (c.position[i] - self.target_pos[i]) / self.dt
                    } else {
                        c.velocity[i]
                    };
                }
            }
            None if self.following == Following::Waiting => {}
            None => {
                self.consecutive = self.consecutive.saturating_add(1);
                self.counters.deadline_misses += 1;
                if self.following != Following::Holding && self.consecutive >= self.miss_limit {
                    self.following = Following::Holding;
                    self.recovering = false;
                    self.counters.holds += 1;
                    for i in 0..n {
                        self.ramp_step[i] = self.applied[i].abs() * self.dt / self.hold_ramp_s;
                    }
                } else if self.following == Following::Following {
                    self.following = Following::Missing;
                }
                for (i, d) in desired[..n].iter_mut().enumerate() {
                    *d = if self.following == Following::Holding {
                        let v = self.applied[i];
                        let s = self.ramp_step[i];
                        if v > s {
                            v - s
                        } else if v < -s {
                            v + s
                        } else {
                            0.0
                        }
                    } else {
                        self.applied[i]
                    };
                }
            }
        }
        // -- recovery rate limit
        if self.recovering {
            let mut caught_up = true;
            for (i, d) in desired[..n].iter_mut().enumerate() {
                let a = self.limits[i].max_velocity / self.hold_ramp_s * self.dt;
                let dv = *d - self.applied[i];
                if dv.abs() > a {
                    *d = self.applied[i] + a.copysign(dv);
                    caught_up = false;
                }
            }
            if caught_up {
                self.recovering = false;
            }
        }
        // -- CiA 402, limits, scaling
        for i in 0..n {
            let step = self.sm[i].update(self.inputs[i].statusword);
            self.transitions[i] = step.transition;
            self.latched[i] = step.fault_latched;
            let actual = self.scaling[i].position_from_counts(self.inputs[i].position_actual);
            let enabled = step.state == DriveState::OperationEnabled;
            let mut v = desired[i];
            if !enabled || self.mode != OperatingMode::Csp {
                // CSV: the position reference is the measurement; not enabled: track it so
                // enabling never jumps.
                self.target_pos[i] = actual;
            }
            if !enabled {
                v = 0.0;
            }
            let lim = self.limits[i];
            let before = v;
            v = v.clamp(-lim.max_velocity, lim.max_velocity);
            let p = self.target_pos[i];
            if v > 0.0 && p + v * self.dt > lim.upper {
                v = ((lim.upper - p) / self.dt).max(0.0).min(v);
            } else if v < 0.0 && p + v * self.dt < lim.lower {
                v = ((lim.lower - p) / self.dt).min(0.0).max(v);
            }
            if !v.is_finite() {
                v = 0.0; // unreachable with finite inputs; a NaN never reaches a drive
            }
            if v != before && enabled {
                self.clamped = true;
            }
            self.applied[i] = v;
            if self.mode == OperatingMode::Csp && enabled {
                self.target_pos[i] = (p + v * self.dt).clamp(lim.lower, lim.upper);
            }
            let o = &mut out[i];
            o.controlword = step.controlword;
            o.mode = self.mode.code();
            o.target_velocity = self.scaling[i].velocity_to_counts(v);
            o.target_torque = match (self.mode, self.torque[i]) {
                (OperatingMode::Cst, Some(t)) if enabled => {
                    let actual =
                        self.scaling[i].velocity_from_counts(self.inputs[i].velocity_actual);
                    let m = f64::from(t.max_permille);
                    let tq = (t.gain * (v - actual)).clamp(-m, m);
                    if tq.is_finite() { tq.round() as i16 } else { 0 }
                }
                _ => 0,
            };
            o.target_position = if self.mode == OperatingMode::Csp && enabled {
                self.scaling[i].position_to_counts(self.target_pos[i])
            } else {
                self.inputs[i].position_actual
            };
        }
        if self.clamped {
            self.counters.clamped_cycles += 1;
        }
    }

    /// Takes the inputs of tick `k`'s exchange and builds `JointState` k (`header.cycle = k`,
    /// `t_cycle_ns`; `seq` and `t_produced_ns` are the publisher's). Allocates nothing.
    pub fn finish(
        &mut self,
        k: u64,
        t_cycle_ns: u64,
        inputs: &[AxisInputs],
        status: ExchangeStatus,
    ) -> JointState {
        let n = self.n;
        self.powered = status.powered;
        let mut flags = 0;
        if self.last_good_ns == 0 {
            self.last_good_ns = t_cycle_ns.max(1);
        }
        if status.working_counter_ok && inputs.len() >= n {
            self.inputs[..n].copy_from_slice(&inputs[..n]);
            self.bus_consecutive = 0;
            self.last_good_ns = t_cycle_ns.max(1);
            self.lost = false;
        } else {
            self.counters.bus_misses += 1;
            self.bus_consecutive = self.bus_consecutive.saturating_add(1);
            flags |= INPUTS_STALE;
            let lost = self.bus_lost_ns > 0
                && t_cycle_ns.saturating_sub(self.last_good_ns) >= self.bus_lost_ns;
            if lost && !self.lost {
                self.counters.bus_lost += 1;
                self.inhibited = true;
                self.set_target(Target::Disabled);
            }
            self.lost = lost;
        }
        let mut js = JointState::default();
        js.header.cycle = k;
        js.header.t_cycle_ns = t_cycle_ns;
        js.count = n as u32;
        let mut enabled = true;
        let mut fault = false;
        for i in 0..n {
            let d = &self.inputs[i];
            js.position[i] = self.scaling[i].position_from_counts(d.position_actual);
            js.velocity[i] = self.scaling[i].velocity_from_counts(d.velocity_actual);
            js.statusword[i] = if self.lost { 0 } else { d.statusword };
            let s = DriveState::from_statusword(d.statusword);
            enabled &= s == DriveState::OperationEnabled;
            fault |= s.is_fault();
        }
        if self.lost {
            flags |= BUS_LOST;
            enabled = false;
            fault = false;
        } else if status.powered {
            flags |= JointState::POWERED;
        }
        if self.inhibited {
            flags |= ENABLE_INHIBITED;
        }
        if enabled {
            flags |= JointState::ENABLED;
        }
        if fault {
            flags |= JointState::FAULT;
        }
        if matches!(self.following, Following::Holding | Following::Waiting) {
            flags |= JointState::HOLDING;
        }
        if self.clamped {
            flags |= JointState::CLAMPED;
        }
        js.flags = flags;
        js.cmd_cycle = self.cmd_cycle;
        js.cmd_t_produced_ns = self.cmd_t_ns;
        js.deadline_misses = self.counters.deadline_misses;
        js.consecutive_misses = self.consecutive;
        js
    }

    /// Whether the last `prepare` rejected a malformed or non-finite command.
    pub fn rejected_last(&self) -> bool {
        self.rejected_now
    }
}

#[cfg(test)]
mod tests;
