//! The emulator's loop on a raw socket: receive a frame, let the bus process it, send the
//! reply back (now, or later when a fault holds it back), keep the watchdogs running between
//! frames, and obey control commands.
//!
//! Control commands (one per line on the binary's stdin, or [`Control`] values in process):
//!
//! | command | effect |
//! |---|---|
//! | `drop N` | the next N frames get no reply |
//! | `delay US every N` | every Nth reply is held back US microseconds (the others are not) |
//! | `delay US once` | the next reply is held back |
//! | `delay off` | no more hold-backs |
//! | `wkc N` | the next N replies carry a working counter one too low |
//! | `unplug [K]` | the cable is cut after K SubDevices (default 0: at the main device) |
//! | `replug` | the cable is back |
//! | `power on` / `power off` | the drives' main voltage (statusword bit 4) |
//! | `fault P A` | axis A of the SubDevice at position P faults |
//! | `stats` | one line of JSON with every counter ([`snapshot`]) |
//! | `quit` | the loop ends |

use crate::bus::{Bus, Verdict};
use crate::net::RawSocket;
use std::io::{self, Write};
use std::sync::mpsc::Receiver;

/// A control command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    /// Drop the next N frames.
    Drop(u64),
    /// Hold back every `every`-th reply by `us`.
    Delay {
        /// Microseconds.
        us: u64,
        /// Period in frames.
        every: u64,
    },
    /// Hold back the next reply by this many microseconds.
    DelayOnce(u64),
    /// Stop holding back.
    DelayOff,
    /// Corrupt the working counter of the next N replies.
    Wkc(u64),
    /// Cut the cable after K SubDevices.
    Unplug(usize),
    /// Reconnect.
    Replug,
    /// Main voltage of the drives.
    Power(bool),
    /// Fault of axis `axis` at `position`.
    Fault {
        /// SubDevice position.
        position: usize,
        /// Axis.
        axis: usize,
    },
    /// Print the statistics.
    Stats,
    /// End the loop.
    Quit,
}

/// Parses one control line.
pub fn parse_control(line: &str) -> Result<Control, String> {
    let w: Vec<&str> = line.split_whitespace().collect();
    let num = |i: usize| -> Result<u64, String> {
        w.get(i)
            .ok_or_else(|| format!("{line:?}: a number is missing"))?
            .parse::<u64>()
            .map_err(|e| format!("{line:?}: {e}"))
    };
    Ok(match w.as_slice() {
        ["drop", _] => Control::Drop(num(1)?),
        ["delay", "off"] => Control::DelayOff,
        ["delay", _, "every", _] => Control::Delay {
            us: num(1)?,
            every: num(3)?.max(1),
        },
        ["delay", _, "once"] => Control::DelayOnce(num(1)?),
        ["wkc", _] => Control::Wkc(num(1)?),
        ["unplug"] => Control::Unplug(0),
        ["unplug", _] => Control::Unplug(num(1)? as usize),
        ["replug"] => Control::Replug,
        ["power", "on"] => Control::Power(true),
        ["power", "off"] => Control::Power(false),
        ["fault", _, _] => Control::Fault {
            position: num(1)? as usize,
            axis: num(2)? as usize,
        },
        ["stats"] => Control::Stats,
        ["quit"] => Control::Quit,
        _ => return Err(format!("unknown command {line:?}")),
    })
}

/// CLOCK_MONOTONIC in nanoseconds (the clock of the stages' sample headers).
pub fn now_ns() -> u64 {
    nix::time::clock_gettime(nix::time::ClockId::CLOCK_MONOTONIC)
        .map(|t| t.tv_sec() as u64 * 1_000_000_000 + t.tv_nsec() as u64)
        .unwrap_or(0)
}

/// Applies a command to the bus; `Stats` and `Quit` are the caller's.
pub fn apply(bus: &mut Bus, c: Control, now: u64) {
    match c {
        Control::Drop(n) => bus.faults.drop_next += n,
        Control::Delay { us, every } => {
            bus.faults.delay_us = us;
            bus.faults.delay_every = every;
        }
        Control::DelayOnce(us) => {
            bus.faults.delay_us = us;
            bus.faults.delay_once = true;
        }
        Control::DelayOff => {
            bus.faults.delay_every = 0;
            bus.faults.delay_once = false;
        }
        Control::Wkc(n) => bus.faults.wkc_next += n,
        Control::Unplug(k) => bus.unplug(k, now),
        Control::Replug => bus.replug(now),
        Control::Power(on) => {
            for e in &mut bus.escs {
                for a in e.app.axes_mut() {
                    a.powered = on;
                }
            }
        }
        Control::Fault { position, axis } => {
            if let Some(a) = bus
                .escs
                .get_mut(position)
                .and_then(|e| e.app.axes_mut().get_mut(axis))
            {
                a.fault(0xFF01);
            }
        }
        Control::Stats | Control::Quit => {}
    }
}

/// Every counter of the bus as JSON.
pub fn snapshot(bus: &Bus, now: u64) -> serde_json::Value {
    let subdevices: Vec<serde_json::Value> = bus
        .escs
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let (error, code) = e.al_error();
            let c = &e.clock;
            serde_json::json!({
                "position": i,
                "name": e.spec.name,
                "station": e.station(),
                "al_state": e.al_state(),
                "al_error": error,
                "al_code": code,
                "stats": e.stats,
                "dc": {
                    "present": c.present,
                    "activation": c.activation,
                    "sync0_running": c.sync0_running,
                    "start_in_past": c.start_in_past,
                    "sync0_cycle_ns": c.sync0_cycle,
                    "pulses": c.pulses(now),
                    "system_time_diff_ns": c.diff_ns,
                    "compensations": c.compensations,
                    "offset_ns": c.offset,
                    "delay_ns": c.delay,
                    "phase": c.phase,
                },
                "sync_mode": e.od.uint(0x1C32, 1),
                "axes": e.app.axes().iter().map(|a| {
                    let f = a.feedback();
                    serde_json::json!({
                        "state": a.state(),
                        "statusword": f.statusword,
                        "mode": f.mode_display,
                        "position": a.position(),
                        "velocity": f.velocity_actual,
                        "error_code": f.error_code,
                    })
                }).collect::<Vec<_>>(),
            })
        })
        .collect();
    serde_json::json!({
        "t_ns": now,
        "bus": bus.stats,
        "faults": bus.faults,
        "subdevices": subdevices,
    })
}

/// Options of [`run`].
#[derive(Debug, Clone, Copy, Default)]
pub struct RunOptions {
    /// Spin on the socket instead of sleeping in poll (lower latency, one busy CPU).
    pub busy_poll: bool,
    /// Run the loop's thread under SCHED_FIFO at this priority (needs CAP_SYS_NICE).
    pub fifo_priority: Option<i32>,
    /// Pin the loop's thread to this CPU.
    pub cpu: Option<usize>,
}

/// Applies the real-time options to the calling thread.
pub fn apply_rt(opts: &RunOptions) -> Result<(), String> {
    if let Some(cpu) = opts.cpu {
        // SAFETY: a zeroed cpu_set_t is valid; CPU_SET writes within it.
        let r = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if r != 0 {
            return Err(format!(
                "sched_setaffinity: {}",
                std::io::Error::last_os_error()
            ));
        }
    }
    if let Some(p) = opts.fifo_priority {
        let param = libc::sched_param { sched_priority: p };
        // SAFETY: a valid sched_param; 0 is the calling thread.
        let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if r != 0 {
            return Err(format!(
                "sched_setscheduler: {}",
                std::io::Error::last_os_error()
            ));
        }
    }
    Ok(())
}

/// Runs the bus on `sock` until `Quit` (or the control channel closes); `Stats` lines go to
/// `out`.
pub fn run(
    bus: &mut Bus,
    sock: &RawSocket,
    control: &Receiver<Control>,
    out: &mut dyn Write,
    opts: RunOptions,
) -> io::Result<()> {
    let mut buf = vec![0u8; 2048];
    let mut held: Vec<(u64, Vec<u8>)> = Vec::new();
    loop {
        let now = now_ns();
        loop {
            match control.try_recv() {
                Ok(Control::Quit) | Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                    return Ok(());
                }
                Ok(Control::Stats) => {
                    writeln!(out, "{}", snapshot(bus, now))?;
                    out.flush()?;
                }
                Ok(c) => apply(bus, c, now),
                Err(std::sync::mpsc::TryRecvError::Empty) => break,
            }
        }
        held.retain(|(due, frame)| {
            if *due <= now {
                let _ = sock.send(frame);
                false
            } else {
                true
            }
        });
        bus.tick(now);
        let timeout = if opts.busy_poll {
            0
        } else {
            let next_due = held.iter().map(|h| h.0).min();
            let ms = next_due.map_or(1, |d| (d.saturating_sub(now) / 1_000_000).clamp(0, 1));
            ms as i32
        };
        let Some(n) = sock.recv(&mut buf, timeout)? else {
            continue;
        };
        let t = now_ns();
        let frame = &mut buf[..n];
        match bus.process(frame, t) {
            Verdict::Drop => {}
            Verdict::Reply { delay_us: 0 } => sock.send(frame)?,
            Verdict::Reply { delay_us } => held.push((t + delay_us * 1000, frame.to_vec())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_lines() {
        assert_eq!(parse_control("drop 3"), Ok(Control::Drop(3)));
        assert_eq!(
            parse_control("delay 2000 every 1000"),
            Ok(Control::Delay {
                us: 2000,
                every: 1000
            })
        );
        assert_eq!(parse_control("delay 5 once"), Ok(Control::DelayOnce(5)));
        assert_eq!(parse_control("unplug"), Ok(Control::Unplug(0)));
        assert_eq!(parse_control("unplug 2"), Ok(Control::Unplug(2)));
        assert_eq!(
            parse_control("fault 1 0"),
            Ok(Control::Fault {
                position: 1,
                axis: 0
            })
        );
        assert!(parse_control("drop x").is_err());
        assert!(parse_control("explode").is_err());
    }
}
