//! One simulator step: 9 drives + kinematics + band + tactile every 4th exchange.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::Path;
use touchplan_ipc::ProcessDataOut;
use touchplan_sim::drive::{cw, mode};
use touchplan_sim::{PowerMode, Sim, SimConfig};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

fn bench(c: &mut Criterion) {
    let mut cfg = SimConfig::load_with_base(Path::new(ROOT).join("config/sim/default.toml"), ROOT)
        .expect("config");
    cfg.file.power.mode = PowerMode::AlwaysOn;
    let mut sim = Sim::new(&cfg, 0).expect("sim");
    let n = sim.drive_count();
    let mut out = ProcessDataOut {
        count: n as u32,
        ..Default::default()
    };
    let mut cycle = 1u64;
    for cwd in [0, cw::SHUTDOWN, cw::SWITCH_ON, cw::ENABLE_OPERATION] {
        for d in &mut out.drives[..n] {
            d.controlword = cwd;
            d.mode = mode::CSV;
        }
        out.header.cycle = cycle;
        sim.step(&out, cycle * 1_000_000);
        cycle += 1;
    }
    // A slow oscillation so the arm stays within its limits for any number of iterations.
    c.bench_function("sim_step", |b| {
        b.iter(|| {
            let phase = (cycle as f64 * 0.001).sin() * 0.05;
            for i in 0..n {
                let cpu = sim.drive(i).map_or(1.0, |d| d.params().counts_per_unit);
                out.drives[i].target_velocity = (phase * cpu) as i32;
            }
            out.header.cycle = cycle;
            let r = sim.step(black_box(&out), cycle * 1_000_000);
            cycle += 1;
            black_box(r)
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
