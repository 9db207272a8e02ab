//! One emulated CiA 402 axis (IEC 61800-7-201, device side): the power state machine driven by
//! the controlword, the cyclic synchronous modes (csp 8, csv 9, cst 10) integrating a position,
//! and the reaction to a lost connection (the SyncManager watchdog: the abort connection option
//! code 0x6007).
//!
//! | state | statusword bits 6, 5, 3..0 |
//! |---|---|
//! | Not ready to switch on | `0 x 0000` |
//! | Switch on disabled | `1 x 0000` |
//! | Ready to switch on | `0 1 0001` |
//! | Switched on | `0 1 0011` |
//! | Operation enabled | `0 1 0111` |
//! | Quick stop active | `0 0 0111` |
//! | Fault reaction active | `0 x 1111` |
//! | Fault | `0 x 1000` |
//!
//! Controlword commands (bit 7 fault reset, 3 enable operation, 2 quick stop (low active),
//! 1 enable voltage, 0 switch on): shutdown `x110`, switch on `0111`, enable operation `1111`,
//! disable voltage `xx0x`, quick stop `x01x`, disable operation `0111` (from Operation enabled),
//! fault reset: a rising edge of bit 7. Switching on needs the main voltage (statusword bit 4).

use crate::device::AxisPhysics;

/// The power states.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum State {
    /// Not ready to switch on.
    NotReady,
    /// Switch on disabled.
    SwitchOnDisabled,
    /// Ready to switch on.
    Ready,
    /// Switched on.
    SwitchedOn,
    /// Operation enabled.
    Enabled,
    /// Quick stop active.
    QuickStop,
    /// Fault reaction active.
    FaultReaction,
    /// Fault.
    Fault,
}

impl State {
    fn bits(self) -> u16 {
        match self {
            State::NotReady => 0x0000,
            State::SwitchOnDisabled => 0x0040,
            State::Ready => 0x0021,
            State::SwitchedOn => 0x0023,
            State::Enabled => 0x0027,
            State::QuickStop => 0x0007,
            State::FaultReaction => 0x000F,
            State::Fault => 0x0008,
        }
    }
}

/// Error code of a lost connection (0x603F): CiA 301 "communication error".
pub const ERROR_CONNECTION: u16 = 0x8100;

/// The process data of one axis, as the main device wrote it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Command {
    /// 0x6040.
    pub controlword: u16,
    /// 0x6060.
    pub mode: i8,
    /// 0x607A (counts).
    pub target_position: i32,
    /// 0x60FF (counts/s).
    pub target_velocity: i32,
    /// 0x6071 (0.1 % of rated torque).
    pub target_torque: i16,
}

/// The process data of one axis, to the main device.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Feedback {
    /// 0x6041.
    pub statusword: u16,
    /// 0x6061.
    pub mode_display: i8,
    /// 0x6064 (counts).
    pub position_actual: i32,
    /// 0x606C (counts/s).
    pub velocity_actual: i32,
    /// 0x6077.
    pub torque_actual: i16,
    /// 0x603F.
    pub error_code: u16,
}

/// One axis.
#[derive(Debug, Clone)]
pub struct Axis {
    p: AxisPhysics,
    state: State,
    mode: i8,
    q: f64,
    v: f64,
    torque: i16,
    last_cw: u16,
    error_code: u16,
    /// Main voltage present (statusword bit 4).
    pub powered: bool,
    /// Quick stop option code 0x605A (2: stop, then Switch on disabled; 6: stop, stay).
    pub quick_stop_option: i16,
    /// Abort connection option code 0x6007 (0 none, 1 fault, 2 disable voltage, 3 quick stop).
    pub abort_option: i16,
}

impl Axis {
    /// An axis at its initial position, powered, in Not ready to switch on.
    pub fn new(p: AxisPhysics) -> Self {
        Self {
            q: p.initial_position,
            p,
            state: State::NotReady,
            mode: 0,
            v: 0.0,
            torque: 0,
            last_cw: 0,
            error_code: 0,
            powered: true,
            quick_stop_option: 6,
            abort_option: 1,
        }
    }

    /// The state.
    pub fn state(&self) -> State {
        self.state
    }

    /// Position (counts, not quantized).
    pub fn position(&self) -> f64 {
        self.q
    }

    /// The connection to the main device is lost (the SyncManager watchdog expired): the
    /// reaction of 0x6007.
    pub fn connection_lost(&mut self) {
        if !matches!(
            self.state,
            State::Enabled | State::QuickStop | State::SwitchedOn
        ) {
            return;
        }
        match self.abort_option {
            1 => self.fault(ERROR_CONNECTION),
            2 => self.state = State::SwitchOnDisabled,
            3 if self.state == State::Enabled => self.state = State::QuickStop,
            3 => self.state = State::SwitchOnDisabled,
            _ => {}
        }
    }

    /// Raises a fault (the fault reaction decelerates first when there is torque).
    pub fn fault(&mut self, code: u16) {
        self.error_code = code;
        self.state = match self.state {
            State::Enabled | State::QuickStop => State::FaultReaction,
            State::FaultReaction => State::FaultReaction,
            _ => State::Fault,
        };
    }

    fn transition(&mut self, cw: u16) {
        let edge = cw & 0x80 != 0 && self.last_cw & 0x80 == 0;
        self.last_cw = cw;
        let disable_voltage = cw & 0x02 == 0;
        let quick_stop = !disable_voltage && cw & 0x04 == 0;
        let shutdown = cw & 0x87 == 0x06;
        let switch_on = cw & 0x8F == 0x07;
        let enable = cw & 0x8F == 0x0F;
        use State::*;
        self.state = match self.state {
            NotReady => SwitchOnDisabled, // transition 1: the self test passed
            SwitchOnDisabled if shutdown => Ready,
            Ready if disable_voltage || quick_stop => SwitchOnDisabled,
            Ready if (switch_on || enable) && self.powered => {
                if enable {
                    Enabled
                } else {
                    SwitchedOn
                }
            }
            SwitchedOn if disable_voltage || quick_stop => SwitchOnDisabled,
            SwitchedOn if shutdown => Ready,
            SwitchedOn if enable => Enabled,
            Enabled if disable_voltage => SwitchOnDisabled,
            Enabled if quick_stop => QuickStop,
            Enabled if shutdown => Ready,
            Enabled if switch_on => SwitchedOn,
            QuickStop if disable_voltage => SwitchOnDisabled,
            QuickStop if enable && self.v == 0.0 && self.quick_stop_option >= 5 => Enabled,
            Fault if edge => {
                self.error_code = 0;
                SwitchOnDisabled
            }
            s => s,
        };
        if !self.powered && matches!(self.state, SwitchedOn | Enabled | QuickStop) {
            self.state = SwitchOnDisabled; // the main voltage went away
        }
    }

    /// One step of `dt` seconds with the latest command.
    pub fn step(&mut self, c: &Command, dt: f64) -> Feedback {
        self.transition(c.controlword);
        if self.state == State::Enabled && matches!(c.mode, 8..=10) {
            self.mode = c.mode;
        } else if !matches!(self.state, State::Enabled) {
            self.mode = if matches!(c.mode, 8..=10) {
                c.mode
            } else {
                self.mode
            };
        }
        let p = self.p;
        let alpha = if p.tau_s > 0.0 {
            1.0 - (-dt / p.tau_s).exp()
        } else {
            1.0
        };
        self.torque = 0;
        match self.state {
            State::Enabled => match self.mode {
                8 => {
                    let target = f64::from(c.target_position);
                    let dq = ((target - self.q) * alpha)
                        .clamp(-p.max_velocity * dt, p.max_velocity * dt);
                    self.q += dq;
                    self.v = if dt > 0.0 { dq / dt } else { 0.0 };
                }
                9 => {
                    let vc = f64::from(c.target_velocity).clamp(-p.max_velocity, p.max_velocity);
                    self.v += (vc - self.v) * alpha;
                    self.q += self.v * dt;
                }
                10 => {
                    self.torque = c.target_torque;
                    let a = f64::from(c.target_torque) * p.accel_per_permille
                        - p.friction_per_s * self.v;
                    self.v = (self.v + a * dt).clamp(-p.max_velocity, p.max_velocity);
                    self.q += self.v * dt;
                }
                _ => self.v = 0.0,
            },
            State::QuickStop | State::FaultReaction => {
                let dv = p.quick_stop_decel * dt;
                self.v = if self.v.abs() <= dv {
                    0.0
                } else {
                    self.v - dv * self.v.signum()
                };
                self.q += self.v * dt;
                if self.v == 0.0 {
                    if self.state == State::FaultReaction {
                        self.state = State::Fault;
                    } else if self.quick_stop_option < 5 {
                        self.state = State::SwitchOnDisabled;
                    }
                }
            }
            _ => self.v = 0.0,
        }
        self.feedback()
    }

    /// The feedback of the current state.
    pub fn feedback(&self) -> Feedback {
        let mut sw = self.state.bits() | (1 << 9); // remote
        if self.powered {
            sw |= 1 << 4;
        }
        if self.state == State::Enabled && matches!(self.mode, 8..=10) {
            sw |= 1 << 12; // follows the command value
        }
        Feedback {
            statusword: sw,
            mode_display: self.mode,
            position_actual: self.q.round() as i32,
            velocity_actual: self.v.round() as i32,
            torque_actual: self.torque,
            error_code: self.error_code,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(cw: u16, mode: i8) -> Command {
        Command {
            controlword: cw,
            mode,
            ..Default::default()
        }
    }

    fn enabled(mode: i8) -> Axis {
        let mut a = Axis::new(AxisPhysics {
            tau_s: 0.0,
            ..Default::default()
        });
        for cw in [0x00, 0x06, 0x07, 0x0F] {
            a.step(&cmd(cw, mode), 0.001);
        }
        assert_eq!(a.state(), State::Enabled);
        a
    }

    #[test]
    fn statuswords_of_the_enable_sequence() {
        let mut a = Axis::new(AxisPhysics::default());
        let seq = [
            (0x00, 0x0250),
            (0x06, 0x0231),
            (0x07, 0x0233),
            (0x0F, 0x0237),
        ];
        for (cw, sw) in seq {
            assert_eq!(
                a.step(&cmd(cw, 9), 0.001).statusword & 0x02FF,
                sw,
                "cw {cw:#x}"
            );
        }
        assert_ne!(a.feedback().statusword & (1 << 12), 0);
        // without main voltage switching on is refused
        let mut a = Axis::new(AxisPhysics::default());
        a.powered = false;
        for cw in [0x00, 0x06, 0x07, 0x0F] {
            a.step(&cmd(cw, 9), 0.001);
        }
        assert_eq!(a.state(), State::Ready);
        assert_eq!(a.feedback().statusword & 0x10, 0);
    }

    #[test]
    fn csv_csp_cst_integrate_the_position() {
        let mut a = enabled(9);
        let c = Command {
            controlword: 0x0F,
            mode: 9,
            target_velocity: 1000,
            ..Default::default()
        };
        for _ in 0..1000 {
            a.step(&c, 0.001);
        }
        assert!((a.position() - 1000.0).abs() < 1e-6, "{}", a.position());
        let mut a = enabled(8);
        let c = Command {
            controlword: 0x0F,
            mode: 8,
            target_position: 500,
            ..Default::default()
        };
        let f = a.step(&c, 0.001);
        assert_eq!((f.position_actual, f.mode_display), (500, 8));
        let mut a = enabled(10);
        let c = Command {
            controlword: 0x0F,
            mode: 10,
            target_torque: 10,
            ..Default::default()
        };
        let f = a.step(&c, 0.001);
        // v = 10 * 1e5 * 1e-3 = 1000 counts/s after the first ms, q = v dt
        assert_eq!(
            (f.velocity_actual, f.position_actual, f.torque_actual),
            (1000, 1, 10)
        );
    }

    #[test]
    fn the_watchdog_faults_and_a_reset_edge_recovers() {
        let mut a = enabled(9);
        a.connection_lost();
        assert_eq!(a.state(), State::FaultReaction);
        let f = a.step(&cmd(0x0F, 9), 0.001);
        assert_eq!(a.state(), State::Fault);
        assert_eq!(
            (f.statusword & 0x4F, f.error_code),
            (0x08, ERROR_CONNECTION)
        );
        a.step(&cmd(0x80, 9), 0.001);
        assert_eq!(a.state(), State::SwitchOnDisabled);
        assert_eq!(a.feedback().error_code, 0);
        // abort option 3: quick stop instead
        let mut a = enabled(9);
        a.abort_option = 3;
        a.connection_lost();
        assert_eq!(a.state(), State::QuickStop);
        let mut a = enabled(9);
        a.abort_option = 0;
        a.connection_lost();
        assert_eq!(a.state(), State::Enabled);
    }
}
