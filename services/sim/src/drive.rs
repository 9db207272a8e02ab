//! A simulated CiA 402 drive (device side): the statusword/controlword state machine, cyclic
//! synchronous velocity (mode 9) and position (mode 8), limits, encoder quantization, an
//! injectable fault and the process-data watchdog.
//!
//! The vocabulary (statusword and controlword bits, the states, the mode codes) is the drive
//! contract's, `touchplan_drive::cia402`, which the ethercat stage speaks too; this module is
//! the drive's behaviour.
//!
//! # State machine (CiA 402 / IEC 61800-7-201, device side)
//!
//! | state | statusword (bits 6, 5, 3..0) | left by |
//! |---|---|---|
//! | Not ready to switch on | `0x0000` | power on -> Switch on disabled (transition 1) |
//! | Switch on disabled | `0x0040` | Shutdown (2) |
//! | Ready to switch on | `0x0021` | Switch on (3), Disable voltage / Quick stop (7) |
//! | Switched on | `0x0023` | Enable operation (4), Shutdown (6), Disable voltage (10) |
//! | Operation enabled | `0x0027` | Disable operation (5), Shutdown (8), Disable voltage (9), Quick stop (11) |
//! | Quick stop active | `0x0007` | Enable operation (16), Disable voltage (12) |
//! | Fault reaction active | `0x000F` | stopped -> Fault (14) |
//! | Fault | `0x0008` | rising edge of controlword bit 7 (15), only once the cause is gone |
//!
//! Besides, bit 4 (voltage enabled) is set while the relay is energized, bit 9 (remote) always,
//! bit 10 (target reached) when the velocity (CSV) or position (CSP) is within its window,
//! bit 11 (internal limit active) when a command was limited or the joint sits on a hard stop,
//! bit 12 (drive follows the command value) in Operation enabled with a cyclic mode.
//!
//! Controlword commands (bits 7, 3..0): Shutdown `0xxx x110`, Switch on `0xxx 0111`,
//! Switch on + Enable operation `0xxx 1111` (from Ready to switch on: transitions 3 + 4 in one
//! exchange, as most drives allow), Disable voltage `0xxx xx0x`, Quick stop `0xxx x01x`,
//! Disable operation `0xxx 0111`, Enable operation `0xxx 1111`, Fault reset: bit 7 rising.
//!
//! Quick stop option code 6: decelerate with the quick-stop ramp and stay in Quick stop active.
//! Fault reaction: decelerate with the quick-stop ramp, then Fault. In every state without
//! torque (all but Operation enabled, Quick stop active and Fault reaction active) the brake
//! holds: the velocity is zero at once. Without power (relay off) the drive is Not ready to
//! switch on, statusword `0x0000` (voltage disabled), and does not move.
//!
//! # Motion (one exchange = one step of `dt`)
//!
//! - CSV: the command `v_c` (clamped to the velocity limit) drives a first-order lag with time
//!   constant `tau`, discretized exactly: `v += (v_c - v) (1 - exp(-dt / tau))`; then
//!   `q += v dt`.
//! - CSP: the position follows the target through the same first-order lag,
//!   `q += (q_t - q) (1 - exp(-dt / tau))`, with the step limited to `v_max dt`; `v = dq / dt`.
//! - Hard stops: a position beyond `[lower, upper]` is clamped to the limit and the velocity
//!   zeroed.
//! - Encoder (the scaling of `config/ethercat/drives.toml`):
//!   `position_actual = round(sign * (q - offset) * counts_per_unit)` (counts),
//!   `velocity_actual = round(sign * v * counts_per_unit)` (counts/s).

use touchplan_ipc::{DriveInputs, DriveOutputs};

/// The drive's power states: the contract's [`touchplan_drive::DriveState`] (the simulated
/// drive never reports `Unknown`).
pub use touchplan_drive::DriveState as State;
pub use touchplan_drive::cia402::{controlword as cw, mode, statusword as sw};

/// Error codes (0x603F) the simulated drive reports.
pub mod error_code {
    pub use touchplan_drive::cia402::error_code::{NONE, WATCHDOG};
    /// A fault injected through `SimControl::DRIVE_FAULT` (manufacturer specific).
    pub const INJECTED: u16 = 0xFF01;
}

/// The static parameters of one simulated drive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriveParams {
    /// Encoder counts per joint unit (m or rad).
    pub counts_per_unit: f64,
    /// +1 or -1: direction of the counts relative to the joint.
    pub sign: f64,
    /// Joint position at zero counts (joint units), as in `config/ethercat/drives.toml`.
    pub offset: f64,
    /// Velocity lag time constant (s); 0 = no lag.
    pub tau_s: f64,
    /// Lower hard stop (joint units).
    pub lower: f64,
    /// Upper hard stop (joint units).
    pub upper: f64,
    /// Velocity limit (joint units / s).
    pub max_velocity: f64,
    /// Quick-stop and fault-reaction deceleration (joint units / s^2).
    pub quick_stop_decel: f64,
    /// Process-data watchdog (ns); 0 disables it.
    pub watchdog_ns: u64,
    /// Target-reached window in CSV (joint units / s).
    pub velocity_window: f64,
    /// Target-reached window in CSP (joint units).
    pub position_window: f64,
}

impl DriveParams {
    /// Counts of a joint position (unrounded).
    pub fn counts_of(&self, q: f64) -> f64 {
        self.sign * (q - self.offset) * self.counts_per_unit
    }

    /// Joint position of counts.
    pub fn position_of(&self, counts: f64) -> f64 {
        self.sign * counts / self.counts_per_unit + self.offset
    }

    /// Joint velocity of counts/s.
    pub fn velocity_of(&self, counts_per_s: f64) -> f64 {
        counts_per_s * self.sign / self.counts_per_unit
    }
}

/// One simulated drive.
#[derive(Clone, Copy, Debug)]
pub struct Drive {
    params: DriveParams,
    /// Lag factor `1 - exp(-dt / tau)`.
    alpha: f64,
    dt: f64,
    state: State,
    q: f64,
    v: f64,
    mode_display: i8,
    last_controlword: u16,
    error_code: u16,
    /// An injected fault is present (cleared by `clear_fault`).
    injected_fault: bool,
    /// The last command was limited or the joint is on a hard stop.
    limited: bool,
    target_reached: bool,
    /// Added to the position the encoder reports (an injected encoder fault).
    encoder_offset: f64,
}

impl Drive {
    /// A drive at joint position `q0`, unpowered, stepping `dt` seconds per exchange.
    pub fn new(params: DriveParams, q0: f64, dt: f64) -> Self {
        let alpha = if params.tau_s > 0.0 {
            1.0 - (-dt / params.tau_s).exp()
        } else {
            1.0
        };
        Self {
            params,
            alpha,
            dt,
            state: State::NotReadyToSwitchOn,
            q: q0.clamp(params.lower, params.upper),
            v: 0.0,
            mode_display: 0,
            last_controlword: 0,
            error_code: error_code::NONE,
            injected_fault: false,
            limited: false,
            target_reached: false,
            encoder_offset: 0.0,
        }
    }

    /// From now on the encoder reports `offset` (joint units) off the true position; 0 clears.
    /// The motion is unaffected (the hard stops act on the true position).
    pub fn set_encoder_offset(&mut self, offset: f64) {
        self.encoder_offset = offset;
    }

    /// The parameters.
    pub fn params(&self) -> &DriveParams {
        &self.params
    }

    /// The state machine state.
    pub fn state(&self) -> State {
        self.state
    }

    /// The true joint position (joint units, not quantized).
    pub fn position(&self) -> f64 {
        self.q
    }

    /// The true joint velocity (joint units / s).
    pub fn velocity(&self) -> f64 {
        self.v
    }

    /// The error code (0x603F).
    pub fn error_code(&self) -> u16 {
        self.error_code
    }

    /// Raises a fault (injected): Fault reaction active, then Fault; a fault reset is refused
    /// until [`clear_fault`](Self::clear_fault).
    pub fn inject_fault(&mut self) {
        self.injected_fault = true;
        self.raise(error_code::INJECTED);
    }

    /// Removes the cause of an injected fault (the drive stays in Fault until reset).
    pub fn clear_fault(&mut self) {
        self.injected_fault = false;
    }

    /// The process-data watchdog expired: fault reaction (only while the power stage is on).
    pub fn watchdog_expired(&mut self) {
        if matches!(
            self.state,
            State::OperationEnabled | State::QuickStopActive | State::SwitchedOn
        ) {
            self.raise(error_code::WATCHDOG);
        }
    }

    fn raise(&mut self, code: u16) {
        self.error_code = code;
        self.state = match self.state {
            State::Fault | State::FaultReactionActive => self.state,
            s if s.has_torque() => State::FaultReactionActive,
            // Without torque (or without power: it shows once power returns) straight to Fault.
            _ => State::Fault,
        };
    }

    /// One exchange: applies `out`, advances the motion by `dt`, returns the inputs.
    /// `powered`: the relay is energized.
    pub fn step(&mut self, out: &DriveOutputs, powered: bool) -> DriveInputs {
        let cw_now = out.controlword;
        let reset_edge =
            cw_now & cw::bit::FAULT_RESET != 0 && self.last_controlword & cw::bit::FAULT_RESET == 0;
        self.last_controlword = cw_now;
        self.limited = false;
        self.target_reached = false;

        if !powered {
            if self.state != State::Fault {
                self.state = State::NotReadyToSwitchOn;
            }
            self.v = 0.0;
        } else {
            self.transition(cw_now, reset_edge);
            if out.mode == mode::CSP || out.mode == mode::CSV {
                self.mode_display = out.mode;
            }
            self.advance(out);
        }
        self.inputs(powered)
    }

    /// The state machine, one controlword.
    fn transition(&mut self, c: u16, reset_edge: bool) {
        let disable_voltage = c & cw::bit::ENABLE_VOLTAGE == 0;
        let quick_stop = !disable_voltage && c & cw::bit::QUICK_STOP == 0;
        let shutdown = c & 0b0111 == cw::SHUTDOWN;
        let switch_on = c & 0b0111 == cw::SWITCH_ON;
        let enable = c & 0b1111 == cw::ENABLE_OPERATION;
        let disable_operation = c & 0b1111 == cw::SWITCH_ON;
        self.state = match self.state {
            // Transition 1: power is there (self test passes at once).
            State::NotReadyToSwitchOn => State::SwitchOnDisabled,
            State::SwitchOnDisabled if shutdown => State::ReadyToSwitchOn,
            State::SwitchOnDisabled => State::SwitchOnDisabled,
            State::ReadyToSwitchOn if disable_voltage || quick_stop => State::SwitchOnDisabled,
            State::ReadyToSwitchOn if enable => State::OperationEnabled,
            State::ReadyToSwitchOn if switch_on => State::SwitchedOn,
            State::ReadyToSwitchOn => State::ReadyToSwitchOn,
            State::SwitchedOn if disable_voltage || quick_stop => State::SwitchOnDisabled,
            State::SwitchedOn if shutdown => State::ReadyToSwitchOn,
            State::SwitchedOn if enable => State::OperationEnabled,
            State::SwitchedOn => State::SwitchedOn,
            State::OperationEnabled if disable_voltage => State::SwitchOnDisabled,
            State::OperationEnabled if quick_stop => State::QuickStopActive,
            State::OperationEnabled if shutdown => State::ReadyToSwitchOn,
            State::OperationEnabled if disable_operation => State::SwitchedOn,
            State::OperationEnabled => State::OperationEnabled,
            State::QuickStopActive if disable_voltage => State::SwitchOnDisabled,
            State::QuickStopActive if enable && self.v == 0.0 => State::OperationEnabled,
            State::QuickStopActive => State::QuickStopActive,
            State::FaultReactionActive if self.v == 0.0 => State::Fault,
            State::FaultReactionActive => State::FaultReactionActive,
            State::Fault if reset_edge && !self.injected_fault => {
                self.error_code = error_code::NONE;
                State::SwitchOnDisabled
            }
            State::Fault => State::Fault,
            // Never entered by this model; like a fresh power-on.
            State::Unknown => State::SwitchOnDisabled,
        };
    }

    /// Motion for one `dt` in the current state.
    fn advance(&mut self, out: &DriveOutputs) {
        let p = self.params;
        match self.state {
            State::OperationEnabled => match self.mode_display {
                mode::CSV => {
                    let mut vc = p.velocity_of(f64::from(out.target_velocity));
                    if vc.abs() > p.max_velocity {
                        vc = vc.clamp(-p.max_velocity, p.max_velocity);
                        self.limited = true;
                    }
                    self.v += (vc - self.v) * self.alpha;
                    self.integrate(self.v * self.dt);
                    self.target_reached = (self.v - vc).abs() <= p.velocity_window;
                }
                mode::CSP => {
                    let target = p.position_of(f64::from(out.target_position));
                    let mut dq = (target - self.q) * self.alpha;
                    let max_dq = p.max_velocity * self.dt;
                    if dq.abs() > max_dq {
                        dq = dq.clamp(-max_dq, max_dq);
                        self.limited = true;
                    }
                    self.v = dq / self.dt;
                    self.integrate(dq);
                    self.target_reached = (target - self.q).abs() <= p.position_window;
                }
                // No cyclic mode selected: hold.
                _ => self.v = 0.0,
            },
            State::QuickStopActive | State::FaultReactionActive => {
                let dv = p.quick_stop_decel * self.dt;
                self.v = if self.v.abs() <= dv {
                    0.0
                } else {
                    self.v - dv * self.v.signum()
                };
                self.integrate(self.v * self.dt);
                self.target_reached = self.v == 0.0;
                if self.state == State::FaultReactionActive && self.v == 0.0 {
                    self.state = State::Fault;
                }
            }
            // The brake holds.
            _ => self.v = 0.0,
        }
    }

    /// `q += dq` against the hard stops.
    fn integrate(&mut self, dq: f64) {
        let p = self.params;
        let q = self.q + dq;
        if q <= p.lower || q >= p.upper {
            self.q = q.clamp(p.lower, p.upper);
            self.v = 0.0;
            self.limited = true;
        } else {
            self.q = q;
        }
    }

    /// The process data inputs of the current state.
    pub fn inputs(&self, powered: bool) -> DriveInputs {
        let mut s = self.state.statusword_bits() | sw::REMOTE;
        if powered {
            s |= sw::VOLTAGE_ENABLED;
        }
        if self.target_reached {
            s |= sw::TARGET_REACHED;
        }
        if self.limited {
            s |= sw::INTERNAL_LIMIT;
        }
        if self.state == State::OperationEnabled
            && (self.mode_display == mode::CSP || self.mode_display == mode::CSV)
        {
            s |= sw::FOLLOWS_COMMAND;
        }
        let p = &self.params;
        DriveInputs {
            statusword: s,
            mode_display: self.mode_display,
            pad: 0,
            position_actual: quantize(p.counts_of(self.q + self.encoder_offset)),
            velocity_actual: quantize(p.sign * self.v * p.counts_per_unit),
            error_code: self.error_code,
            pad2: 0,
        }
    }
}

/// Rounds to the nearest count, saturating at the i32 range (NaN -> 0).
fn quantize(x: f64) -> i32 {
    // `as` saturates and maps NaN to 0.
    x.round() as i32
}
