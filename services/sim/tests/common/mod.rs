//! Shared helpers of the integration tests.
#![allow(dead_code)]

use std::path::Path;
use touchplan_ipc::{PowerCommand, ProcessDataOut};
use touchplan_sim::drive::{cw, mode};
use touchplan_sim::{PowerMode, Sim, SimConfig};

pub const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
pub const MS: u64 = 1_000_000;

pub fn config() -> SimConfig {
    SimConfig::load_with_base(Path::new(ROOT).join("config/sim/default.toml"), ROOT)
        .expect("default config loads")
}

/// A config with the relay always on and the obstacle as configured.
pub fn always_on() -> SimConfig {
    let mut c = config();
    c.file.power.mode = PowerMode::AlwaysOn;
    c
}

/// A request of `n` drives with the same controlword and mode.
pub fn request(cycle: u64, n: usize, controlword: u16, m: i8) -> ProcessDataOut {
    let mut out = ProcessDataOut {
        count: n as u32,
        ..Default::default()
    };
    out.header.cycle = cycle;
    out.header.t_cycle_ns = cycle * MS;
    for d in &mut out.drives[..n] {
        d.controlword = controlword;
        d.mode = m;
    }
    out
}

/// Steps `sim` through the enable sequence (shutdown, switch on, enable operation) in CSV,
/// one exchange per 1 ms from `*cycle`.
pub fn enable(sim: &mut Sim, cycle: &mut u64) {
    let n = sim.drive_count();
    for c in [0, cw::SHUTDOWN, cw::SWITCH_ON, cw::ENABLE_OPERATION] {
        let out = request(*cycle, n, c, mode::CSV);
        sim.step(&out, *cycle * MS);
        *cycle += 1;
    }
}

pub fn power_cmd(energize: u32, t_ns: u64, timeout_ns: u64) -> PowerCommand {
    let mut c = PowerCommand {
        energize,
        timeout_ns,
        ..Default::default()
    };
    c.header.t_produced_ns = t_ns;
    c
}
