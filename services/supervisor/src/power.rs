//! The power relay: energized only while the supervisor keeps refreshing it (dead-man).
//!
//! Two backends behind one [`Relay`]:
//!
//! - **sim** (`power.relay = "sim"`): every refresh is a [`PowerCommand`] on `power/command`
//!   with the timeout; the owner of the relay (the sim stage) energizes on `energize = 1` and
//!   drops the relay by itself when no refresh arrives within the timeout, so a supervisor that
//!   dies or hangs cuts power after `timeout_ms`.
//! - **gpio** (`power.relay = "gpio"`): the supervisor drives a GPIO line through the Linux GPIO
//!   character device (gpiocdev). `drive = "level"` holds the line active while energized and
//!   inactive otherwise; the kernel releases the line when the process dies, and what a released
//!   line does is the chip's business (many keep the last value), so wire the relay with a
//!   pull to inactive *and* prefer `drive = "toggle"` with a charge-pump / watchdog relay: the
//!   line toggles at every refresh and the relay drops within its own timeout when the toggling
//!   stops, whether the supervisor died or hangs. The supervisor publishes the relay's state on
//!   `power/relay` itself (there is no other owner).
//!
//! Both also publish the [`PowerCommand`] refreshes, so tools and recorders see the same stream.

use crate::launch::{GpioDrive, GpioSpec, PowerSpec, RelayKind};
use anyhow::Context;
use touchplan_ipc::{IoxNode, Namespace, PowerCommand, Publisher, RelayState, topics};

/// The relay as the supervisor drives it.
pub struct Relay {
    command: Publisher<PowerCommand>,
    timeout_ns: u64,
    gpio: Option<GpioRelay>,
    /// When the last energizing refresh went out (0: none since the last cut).
    last_on_ns: u64,
}

/// What a [`Relay::refresh`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refresh {
    /// Energized (or kept energized), or cut as asked.
    Done,
    /// Energizing was asked, but the previous energizing refresh is older than the relay's
    /// timeout: the relay has dropped by its dead-man meanwhile (the supervisor was stalled).
    /// The refresh went out as a cut instead: power does not come back by itself after a power
    /// loss (no unexpected restart, EN 60204-1 7.5); the caller latches the cut. The value is
    /// the gap (ns).
    Lapsed(u64),
}

struct GpioRelay {
    request: gpiocdev::Request,
    line: u32,
    drive: GpioDrive,
    phase: bool,
    energized: bool,
    state: Publisher<RelayState>,
    last_refresh_ns: u64,
}

impl Relay {
    /// Opens the relay of a launch file's `[power]` (the GPIO line is requested inactive).
    pub fn open(spec: &PowerSpec, node: &IoxNode, ns: &Namespace) -> anyhow::Result<Self> {
        let command = topics::POWER_COMMAND.publisher(node, ns)?;
        let gpio = match (spec.relay, &spec.gpio) {
            (RelayKind::Gpio, Some(g)) => Some(GpioRelay::open(g, node, ns)?),
            (RelayKind::Gpio, None) => anyhow::bail!("power.relay = \"gpio\" needs [power.gpio]"),
            (RelayKind::Sim, _) => None,
        };
        Ok(Self {
            command,
            timeout_ns: spec.timeout_ms * 1_000_000,
            gpio,
            last_on_ns: 0,
        })
    }

    /// One refresh: energize (and keep energized) or cut now; see [`Refresh`].
    pub fn refresh(&mut self, energize: bool) -> Refresh {
        let now = touchplan_ipc::monotonic_ns();
        let gap = now.saturating_sub(self.last_on_ns);
        let lapsed = energize && self.last_on_ns != 0 && gap > self.timeout_ns;
        let energize = energize && !lapsed;
        self.last_on_ns = if energize { now } else { 0 };
        self.send(energize);
        if lapsed {
            Refresh::Lapsed(gap)
        } else {
            Refresh::Done
        }
    }

    fn send(&mut self, energize: bool) {
        let _ = self.command.send(PowerCommand {
            energize: u32::from(energize),
            timeout_ns: self.timeout_ns,
            ..Default::default()
        });
        if let Some(g) = self.gpio.as_mut() {
            g.refresh(energize);
        }
    }
}

impl GpioRelay {
    fn open(spec: &GpioSpec, node: &IoxNode, ns: &Namespace) -> anyhow::Result<Self> {
        let chip = if spec.chip.starts_with('/') {
            spec.chip.clone()
        } else {
            format!("/dev/{}", spec.chip)
        };
        let mut builder = gpiocdev::Request::builder();
        builder
            .on_chip(&chip)
            .with_consumer("touchplan-relay")
            .with_line(spec.line);
        if spec.active_low {
            builder.as_active_low();
        }
        let request = builder
            .as_output(gpiocdev::line::Value::Inactive)
            .request()
            .with_context(|| {
                format!(
                    "power.gpio: cannot request line {} of {chip} as an output",
                    spec.line
                )
            })?;
        let state = topics::RELAY_STATE.publisher(node, ns)?;
        Ok(Self {
            request,
            line: spec.line,
            drive: spec.drive,
            phase: false,
            energized: false,
            state,
            last_refresh_ns: 0,
        })
    }

    fn refresh(&mut self, energize: bool) {
        use gpiocdev::line::Value;
        let level = match (energize, self.drive) {
            (false, _) => false,
            (true, GpioDrive::Level) => true,
            (true, GpioDrive::Toggle) => {
                self.phase = !self.phase;
                self.phase
            }
        };
        let value = if level {
            Value::Active
        } else {
            Value::Inactive
        };
        let ok = self.request.set_value(self.line, value).is_ok();
        let now = touchplan_ipc::monotonic_ns();
        if energize && ok {
            self.last_refresh_ns = now;
        }
        let energized = energize && ok;
        if energized != self.energized {
            if !ok {
                tracing::error!(line = self.line, "cannot set the relay line: power cut");
            }
            self.energized = energized;
        }
        let _ = self.state.send(RelayState {
            energized: u32::from(energized),
            reason: if energized {
                0
            } else if self.last_refresh_ns == 0 {
                RelayState::CUT_INITIAL
            } else {
                RelayState::CUT_COMMANDED
            },
            last_refresh_ns: self.last_refresh_ns,
            ..Default::default()
        });
    }
}

impl Drop for GpioRelay {
    fn drop(&mut self) {
        let _ = self
            .request
            .set_value(self.line, gpiocdev::line::Value::Inactive);
    }
}
