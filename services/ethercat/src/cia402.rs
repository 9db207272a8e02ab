//! The main-device side of the CiA 402 drive state machine (IEC 61800-7-201); the vocabulary
//! (bits, commands, states) is the drive contract's [`touchplan_drive::cia402`].
//!
//! Per drive, [`Cia402::update`] reads the statusword (0x6041) of the last exchange, decodes
//! the drive's [`DriveState`] and returns the controlword (0x6040) that moves it one step
//! towards the [`Target`]:
//!
//! | state | target Enabled | target Disabled | target QuickStop |
//! |---|---|---|---|
//! | Not ready to switch on | disable voltage (wait: the drive leaves it itself) | disable voltage | disable voltage |
//! | Switch on disabled | shutdown (2) | disable voltage | disable voltage |
//! | Ready to switch on | switch on (3) | disable voltage (7) | disable voltage |
//! | Switched on | enable operation (4) | disable voltage (10) | disable voltage |
//! | Operation enabled | enable operation (keep) | disable voltage (9) | quick stop (11) |
//! | Quick stop active | disable voltage (12), then up again | disable voltage (12) | quick stop (keep) |
//! | Fault reaction active | disable voltage (wait: 14 is automatic) | same | same |
//! | Fault | fault reset edge (15), at most `retries` times | disable voltage | disable voltage |
//!
//! A fault reset is a rising edge of controlword bit 7: the machine sends bit 7 low for
//! [`RESET_LOW_CYCLES`], then high for [`RESET_HIGH_CYCLES`]; each rising edge is one attempt.
//! After `retries` attempts without leaving Fault the drive stays latched in fault (bit 7 low)
//! until [`Cia402::rearm`] (an operator's reset, a power cycle). Reaching Operation enabled
//! re-arms the attempts. Every change of state is reported in [`Step::transition`].
//!
//! ```
//! use touchplan_ethercat::cia402::{Cia402, Target};
//! use touchplan_drive::cia402::{DriveState, controlword};
//! let mut sm = Cia402::new(3);
//! sm.set_target(Target::Enabled);
//! assert_eq!(sm.update(0x0040).controlword, controlword::SHUTDOWN);      // switch on disabled
//! assert_eq!(sm.update(0x0021).controlword, controlword::SWITCH_ON);     // ready to switch on
//! assert_eq!(sm.update(0x0023).controlword, controlword::ENABLE_OPERATION); // switched on
//! let step = sm.update(0x0027);                                            // operation enabled
//! assert_eq!(step.state, DriveState::OperationEnabled);
//! assert_eq!(step.transition, Some((DriveState::SwitchedOn, DriveState::OperationEnabled)));
//! ```

use touchplan_drive::cia402::{DriveState, controlword};

/// Cycles bit 7 is held low before a reset edge.
pub const RESET_LOW_CYCLES: u32 = 5;
/// Cycles bit 7 is held high after a reset edge (drives sample the controlword slowly).
pub const RESET_HIGH_CYCLES: u32 = 10;

/// Where the main device wants the drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Target {
    /// Operation enabled (the drive follows the targets).
    Enabled,
    /// Switch on disabled (no torque).
    #[default]
    Disabled,
    /// Quick stop active (the drive stops on its quick-stop ramp).
    QuickStop,
}

/// The result of one update.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Step {
    /// The controlword to send.
    pub controlword: u16,
    /// The drive's state as decoded.
    pub state: DriveState,
    /// `(from, to)` when the state changed since the last update.
    pub transition: Option<(DriveState, DriveState)>,
    /// The fault-reset attempts are used up: the drive stays in fault.
    pub fault_latched: bool,
}

/// The main-device side state machine of one drive.
#[derive(Debug, Clone, Copy)]
pub struct Cia402 {
    target: Target,
    state: DriveState,
    retries: u32,
    attempts: u32,
    /// Cycles into the current reset pulse (low phase then high phase).
    phase: u32,
}

impl Cia402 {
    /// A machine that tries at most `retries` fault resets; target Disabled.
    pub fn new(retries: u32) -> Self {
        Self {
            target: Target::Disabled,
            state: DriveState::NotReadyToSwitchOn,
            retries,
            attempts: 0,
            phase: 0,
        }
    }

    /// Sets the target state.
    pub fn set_target(&mut self, target: Target) {
        self.target = target;
    }

    /// The target state.
    pub fn target(&self) -> Target {
        self.target
    }

    /// The last decoded state.
    pub fn state(&self) -> DriveState {
        self.state
    }

    /// Fault resets tried since the last re-arm.
    pub fn fault_resets(&self) -> u32 {
        self.attempts
    }

    /// Allows `retries` new fault-reset attempts.
    pub fn rearm(&mut self) {
        self.attempts = 0;
        self.phase = 0;
    }

    /// Reads the statusword of the last exchange and returns the next controlword.
    pub fn update(&mut self, sw: u16) -> Step {
        use controlword::*;
        let state = DriveState::from_statusword(sw);
        let transition = (state != self.state).then_some((self.state, state));
        self.state = state;
        if state != DriveState::Fault {
            self.phase = 0;
        }
        if state == DriveState::OperationEnabled {
            self.attempts = 0;
        }
        let mut latched = false;
        let cw = match (state, self.target) {
            (DriveState::Fault, Target::Enabled) => {
                if self.attempts >= self.retries && self.phase == 0 {
                    latched = true;
                    DISABLE_VOLTAGE
                } else {
                    self.phase += 1;
                    if self.phase <= RESET_LOW_CYCLES {
                        DISABLE_VOLTAGE
                    } else {
                        if self.phase == RESET_LOW_CYCLES + 1 {
                            self.attempts += 1; // the rising edge
                        }
                        if self.phase >= RESET_LOW_CYCLES + RESET_HIGH_CYCLES {
                            self.phase = 0;
                        }
                        FAULT_RESET
                    }
                }
            }
            (DriveState::Fault, _) => {
                latched = self.attempts >= self.retries;
                DISABLE_VOLTAGE
            }
            (DriveState::SwitchOnDisabled, Target::Enabled) => SHUTDOWN,
            (DriveState::ReadyToSwitchOn, Target::Enabled) => SWITCH_ON,
            (DriveState::SwitchedOn, Target::Enabled) => ENABLE_OPERATION,
            (DriveState::OperationEnabled, Target::Enabled) => ENABLE_OPERATION,
            (DriveState::OperationEnabled, Target::QuickStop) => QUICK_STOP,
            (DriveState::QuickStopActive, Target::QuickStop) => QUICK_STOP,
            // Everything else: to (or stay in) Switch on disabled; NotReady, FaultReaction
            // and Unknown leave by themselves.
            _ => DISABLE_VOLTAGE,
        };
        Step {
            controlword: cw,
            state,
            transition,
            fault_latched: latched,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use DriveState::*;
    use touchplan_drive::cia402::controlword::*;

    // Representative statuswords (with and without the don't-care bits set).
    const SW: [(u16, DriveState); 9] = [
        (0x0000, NotReadyToSwitchOn),
        (0x0250, SwitchOnDisabled),
        (0x0231, ReadyToSwitchOn),
        (0x0233, SwitchedOn),
        (0x0637, OperationEnabled),
        (0x0217, QuickStopActive),
        (0x023F, FaultReactionActive),
        (0x0218, Fault),
        (0x0001, Unknown),
    ];

    fn sw_of(s: DriveState) -> u16 {
        SW.iter()
            .find(|(_, d)| *d == s)
            .map(|(w, _)| *w)
            .unwrap_or(0)
    }

    fn cw(target: Target, state: DriveState) -> u16 {
        let mut sm = Cia402::new(3);
        sm.set_target(target);
        sm.update(sw_of(state)).controlword
    }

    #[test]
    fn every_transition_towards_enabled() {
        let t = Target::Enabled;
        assert_eq!(cw(t, NotReadyToSwitchOn), DISABLE_VOLTAGE);
        assert_eq!(cw(t, SwitchOnDisabled), SHUTDOWN); // 2
        assert_eq!(cw(t, ReadyToSwitchOn), SWITCH_ON); // 3
        assert_eq!(cw(t, SwitchedOn), ENABLE_OPERATION); // 4
        assert_eq!(cw(t, OperationEnabled), ENABLE_OPERATION); // stay
        assert_eq!(cw(t, QuickStopActive), DISABLE_VOLTAGE); // 12
        assert_eq!(cw(t, FaultReactionActive), DISABLE_VOLTAGE); // 14 automatic
        assert_eq!(cw(t, Unknown), DISABLE_VOLTAGE);
    }

    #[test]
    fn every_transition_towards_disabled() {
        let t = Target::Disabled;
        for s in [
            NotReadyToSwitchOn,
            SwitchOnDisabled,
            ReadyToSwitchOn,  // 7
            SwitchedOn,       // 10
            OperationEnabled, // 9
            QuickStopActive,  // 12
            FaultReactionActive,
            Fault, // no reset without target Enabled
        ] {
            assert_eq!(cw(t, s), DISABLE_VOLTAGE, "{s:?}");
        }
    }

    #[test]
    fn every_transition_towards_quick_stop() {
        let t = Target::QuickStop;
        assert_eq!(cw(t, OperationEnabled), QUICK_STOP); // 11
        assert_eq!(cw(t, QuickStopActive), QUICK_STOP); // stay
        for s in [
            NotReadyToSwitchOn,
            SwitchOnDisabled,
            ReadyToSwitchOn,
            SwitchedOn,
            FaultReactionActive,
            Fault,
        ] {
            assert_eq!(cw(t, s), DISABLE_VOLTAGE, "{s:?}");
        }
    }

    #[test]
    fn full_enable_sequence_reports_transitions() {
        let mut sm = Cia402::new(3);
        sm.set_target(Target::Enabled);
        let seq = [
            NotReadyToSwitchOn,
            SwitchOnDisabled,
            ReadyToSwitchOn,
            SwitchedOn,
            OperationEnabled,
        ];
        let first = sm.update(sw_of(seq[0]));
        assert_eq!(first.transition, None); // starts in NotReadyToSwitchOn
        for w in seq.windows(2) {
            let s = sm.update(sw_of(w[1]));
            assert_eq!(s.transition, Some((w[0], w[1])));
            assert_eq!(s.state, w[1]);
        }
        assert_eq!(sm.update(sw_of(OperationEnabled)).transition, None);
    }

    #[test]
    fn fault_reset_is_a_rising_edge_with_a_retry_limit() {
        let mut sm = Cia402::new(2);
        sm.set_target(Target::Enabled);
        let mut edges = 0;
        let mut last = DISABLE_VOLTAGE;
        let mut latched_at = None;
        for i in 0..200 {
            let s = sm.update(sw_of(Fault));
            if last & FAULT_RESET == 0 && s.controlword & FAULT_RESET != 0 {
                edges += 1;
            }
            // bit 7 is the only bit ever set in fault
            assert_eq!(s.controlword & !FAULT_RESET, 0);
            if s.fault_latched && latched_at.is_none() {
                latched_at = Some(i);
            }
            last = s.controlword;
        }
        assert_eq!(edges, 2, "exactly `retries` rising edges");
        assert_eq!(sm.fault_resets(), 2);
        let at = latched_at.expect("latched");
        assert_eq!(at, 2 * (RESET_LOW_CYCLES + RESET_HIGH_CYCLES) as usize);
        assert_eq!(last, DISABLE_VOLTAGE);
        // re-arming allows new attempts
        sm.rearm();
        let mut edges = 0;
        let mut last = DISABLE_VOLTAGE;
        for _ in 0..(RESET_LOW_CYCLES + 2) {
            let s = sm.update(sw_of(Fault));
            if last & FAULT_RESET == 0 && s.controlword & FAULT_RESET != 0 {
                edges += 1;
            }
            last = s.controlword;
        }
        assert_eq!(edges, 1);
    }

    #[test]
    fn a_successful_reset_recovers_and_rearms() {
        let mut sm = Cia402::new(1);
        sm.set_target(Target::Enabled);
        for _ in 0..=RESET_LOW_CYCLES {
            sm.update(sw_of(Fault));
        }
        assert_eq!(sm.fault_resets(), 1);
        // the drive accepts: -> Switch on disabled (15), then up to enabled
        let s = sm.update(sw_of(SwitchOnDisabled));
        assert_eq!(s.transition, Some((Fault, SwitchOnDisabled)));
        assert_eq!(s.controlword, SHUTDOWN);
        sm.update(sw_of(ReadyToSwitchOn));
        sm.update(sw_of(SwitchedOn));
        sm.update(sw_of(OperationEnabled));
        assert_eq!(sm.fault_resets(), 0, "enabled re-arms");
        // a new fault gets a new attempt
        let s = sm.update(sw_of(FaultReactionActive));
        assert_eq!(s.controlword, DISABLE_VOLTAGE);
        let mut saw_reset = false;
        for _ in 0..=RESET_LOW_CYCLES {
            saw_reset |= sm.update(sw_of(Fault)).controlword == FAULT_RESET;
        }
        assert!(saw_reset);
    }

    #[test]
    fn quick_stop_then_reenable() {
        let mut sm = Cia402::new(3);
        sm.set_target(Target::QuickStop);
        assert_eq!(sm.update(sw_of(OperationEnabled)).controlword, QUICK_STOP);
        assert_eq!(sm.update(sw_of(QuickStopActive)).controlword, QUICK_STOP);
        sm.set_target(Target::Enabled);
        assert_eq!(
            sm.update(sw_of(QuickStopActive)).controlword,
            DISABLE_VOLTAGE
        );
        assert_eq!(sm.update(sw_of(SwitchOnDisabled)).controlword, SHUTDOWN);
    }
}
