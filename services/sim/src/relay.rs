//! The power relay with its dead-man timeout (DESIGN.md "supervisor: Power").
//!
//! The relay is energized only while `energize = 1` refreshes keep arriving: each refresh is
//! valid for its `timeout_ns` from the moment it was produced (its header's `t_produced_ns`,
//! CLOCK_MONOTONIC of the same host), so an old command replayed from a service's history never
//! energizes anything. `energize = 0` cuts at once. [`PowerMode::AlwaysOn`] energizes it
//! permanently (sim + ethercat without a supervisor).
//!
//! The relay is hardware that hears every refresh when it is sent; the sim process that models
//! it may be late to read them (a busy host). So the gaps are judged by the refreshes' own
//! stamps: a batch of refreshes read late, each within the timeout of the one before, kept the
//! relay energized throughout; a gap between two stamps longer than the timeout is a lapse
//! (the relay dropped in between, and the later refresh energizes it again, as a real one
//! would); the check against the clock ([`Relay::check`]) comes after the batch.

use touchplan_ipc::{PowerCommand, RelayState};

use crate::config::{PowerConfig, PowerMode};

/// The simulated relay.
#[derive(Clone, Copy, Debug)]
pub struct Relay {
    mode: PowerMode,
    require_refresh: bool,
    default_timeout_ns: u64,
    energized: bool,
    reason: u32,
    /// `t_produced_ns` of the newest refresh.
    last_refresh_ns: u64,
    timeout_ns: u64,
}

impl Relay {
    /// A relay: cut (reason `CUT_INITIAL`) unless the mode is always-on.
    pub fn new(config: &PowerConfig) -> Self {
        let always = config.mode == PowerMode::AlwaysOn;
        Self {
            mode: config.mode,
            require_refresh: config.require_refresh,
            default_timeout_ns: (config.default_timeout_ms * 1e6) as u64,
            energized: always,
            reason: if always { 0 } else { RelayState::CUT_INITIAL },
            last_refresh_ns: 0,
            timeout_ns: 0,
        }
    }

    /// The relay is energized.
    pub fn energized(&self) -> bool {
        self.energized
    }

    /// The mode.
    pub fn mode(&self) -> PowerMode {
        self.mode
    }

    /// Applies a command received at `now_ns`; true if the relay changed.
    pub fn command(&mut self, cmd: &PowerCommand, now_ns: u64) -> bool {
        if self.mode == PowerMode::AlwaysOn {
            return false;
        }
        let stamp = cmd.header.t_produced_ns;
        if cmd.energize == 1 {
            let timeout = if cmd.timeout_ns == 0 {
                self.default_timeout_ns
            } else {
                cmd.timeout_ns
            };
            if self.require_refresh && self.energized && stamp > self.last_refresh_ns {
                if stamp - self.last_refresh_ns > self.timeout_ns {
                    // Sent too late after the previous one: the relay dropped in between.
                    self.energized = false;
                    self.reason = RelayState::CUT_TIMEOUT;
                    self.last_refresh_ns = stamp;
                    self.timeout_ns = timeout;
                    return true;
                }
            } else if self.require_refresh && now_ns.saturating_sub(stamp) > timeout {
                // Already expired when it arrived (e.g. an old sample from the history): it
                // energizes nothing (the clock's check comes after the batch).
                return false;
            }
            if stamp >= self.last_refresh_ns {
                self.last_refresh_ns = stamp;
                self.timeout_ns = timeout;
            }
            if !self.energized {
                self.energized = true;
                self.reason = 0;
                return true;
            }
            false
        } else {
            self.last_refresh_ns = self.last_refresh_ns.max(stamp);
            if self.energized || self.reason != RelayState::CUT_COMMANDED {
                self.energized = false;
                self.reason = RelayState::CUT_COMMANDED;
                return true;
            }
            false
        }
    }

    /// The dead-man check at `now_ns`; true if the relay dropped.
    pub fn check(&mut self, now_ns: u64) -> bool {
        if self.mode == PowerMode::Relay
            && self.require_refresh
            && self.energized
            && now_ns.saturating_sub(self.last_refresh_ns) > self.timeout_ns
        {
            self.energized = false;
            self.reason = RelayState::CUT_TIMEOUT;
            return true;
        }
        false
    }

    /// The state to publish (header left to the publisher).
    pub fn state(&self) -> RelayState {
        RelayState {
            energized: u32::from(self.energized),
            reason: if self.energized { 0 } else { self.reason },
            last_refresh_ns: self.last_refresh_ns,
            ..RelayState::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(energize: u32, t: u64, timeout: u64) -> PowerCommand {
        let mut c = PowerCommand {
            energize,
            timeout_ns: timeout,
            ..Default::default()
        };
        c.header.t_produced_ns = t;
        c
    }

    #[test]
    fn dead_man() {
        let mut r = Relay::new(&PowerConfig::default());
        assert!(!r.energized());
        assert_eq!(r.state().reason, RelayState::CUT_INITIAL);
        assert!(r.command(&cmd(1, 1_000, 20_000_000), 1_000));
        assert!(r.energized());
        assert!(!r.check(20_000_000));
        assert!(!r.command(&cmd(1, 15_000_000, 20_000_000), 15_000_100));
        assert!(!r.check(35_000_000));
        assert!(r.check(35_000_001));
        assert_eq!(r.state().reason, RelayState::CUT_TIMEOUT);
        assert!(r.command(&cmd(1, 40_000_000, 20_000_000), 40_000_000));
        assert!(r.command(&cmd(0, 41_000_000, 0), 41_000_000));
        assert_eq!(r.state().reason, RelayState::CUT_COMMANDED);
    }

    #[test]
    fn refreshes_read_late_in_a_batch_kept_it_on_a_gap_between_them_did_not() {
        let mut r = Relay::new(&PowerConfig::default());
        let to = 25_000_000;
        assert!(r.command(&cmd(1, 0, to), 0));
        // The model stalled 40 ms: the refreshes sent every 5 ms meanwhile come in one batch.
        for k in 1..=8u64 {
            assert!(
                !r.command(&cmd(1, k * 5_000_000, to), 40_000_000),
                "refresh {k}"
            );
        }
        assert!(!r.check(40_000_000));
        assert!(r.energized(), "the refreshes were on time: no lapse");
        // A gap of 30 ms between two stamps: dropped in between, energized by the late one.
        assert!(r.command(&cmd(1, 70_000_000, to), 70_000_000));
        assert!(!r.energized());
        assert_eq!(r.state().reason, RelayState::CUT_TIMEOUT);
        assert!(r.command(&cmd(1, 75_000_000, to), 75_000_000));
        assert!(r.energized());
        // No refresh for longer than the timeout by the clock: dropped.
        assert!(r.check(75_000_000 + to + 1));
    }

    #[test]
    fn stale_refresh_does_not_energize() {
        let mut r = Relay::new(&PowerConfig::default());
        assert!(!r.command(&cmd(1, 0, 20_000_000), 100_000_000));
        assert!(!r.energized());
    }

    #[test]
    fn latched_without_refresh_and_always_on() {
        let mut r = Relay::new(&PowerConfig {
            require_refresh: false,
            ..Default::default()
        });
        r.command(&cmd(1, 0, 1), 0);
        assert!(!r.check(u64::MAX));
        assert!(r.energized());
        let mut a = Relay::new(&PowerConfig {
            mode: PowerMode::AlwaysOn,
            ..Default::default()
        });
        assert!(a.energized());
        assert!(!a.command(&cmd(0, 0, 0), 0));
        assert!(!a.check(u64::MAX));
        assert!(a.energized());
    }
}
