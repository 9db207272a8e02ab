//! One cycle's compute for the 9 drives of the stand-in robot: CiA 402 + deadline/hold logic +
//! clamping + scaling (`Cycle::prepare`) and the inverse mapping into a JointState
//! (`Cycle::finish`). Prints the median and p99 of a manual loop too.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;
use touchplan_drive::{AxisInputs, AxisOutputs};
use touchplan_ethercat::config::EthercatConfig;
use touchplan_ethercat::cycle::{Cycle, CycleConfig, ExchangeStatus};
use touchplan_ipc::{JointCommand, MAX_JOINTS};

fn setup() -> (Cycle, JointCommand, [AxisInputs; MAX_JOINTS]) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let cfg = EthercatConfig::load_with_base(root.join("config/ethercat/sim.toml"), &root)
        .expect("config");
    let limits = cfg.joint_limits().expect("limits");
    let cycle = Cycle::new(&CycleConfig::from_config(&cfg, &limits)).expect("cycle");
    let mut cmd = JointCommand {
        count: cycle.len() as u32,
        mode: JointCommand::VELOCITY,
        ..Default::default()
    };
    for (i, v) in cmd.velocity[..cycle.len()].iter_mut().enumerate() {
        *v = 0.1 * (i as f64 - 4.0);
    }
    let mut inputs = [AxisInputs::default(); MAX_JOINTS];
    for (i, d) in inputs.iter_mut().enumerate() {
        d.statusword = 0x0237; // operation enabled
        d.position_actual = 1000 * i as i32;
    }
    (cycle, cmd, inputs)
}

fn step(
    cycle: &mut Cycle,
    k: u64,
    cmd: &mut JointCommand,
    inputs: &[AxisInputs; MAX_JOINTS],
    out: &mut [AxisOutputs; MAX_JOINTS],
) {
    cmd.header.cycle = k - 1;
    cycle.prepare(k, Some(black_box(&*cmd)), out);
    let n = cycle.len();
    let js = cycle.finish(
        k,
        k,
        &inputs[..n],
        ExchangeStatus {
            working_counter_ok: true,
            powered: true,
        },
    );
    black_box(js);
}

fn bench(c: &mut Criterion) {
    let (mut cycle, mut cmd, inputs) = setup();
    let mut out = [AxisOutputs::default(); MAX_JOINTS];
    let mut k = 1;
    c.bench_function("cycle_9_drives", |b| {
        b.iter(|| {
            k += 1;
            step(&mut cycle, k, &mut cmd, &inputs, &mut out);
        })
    });

    let mut samples = Vec::with_capacity(100_000);
    for _ in 0..100_000 {
        k += 1;
        let t = Instant::now();
        step(&mut cycle, k, &mut cmd, &inputs, &mut out);
        samples.push(t.elapsed().as_nanos() as u64);
    }
    samples.sort_unstable();
    let p = |q: f64| samples[((samples.len() - 1) as f64 * q) as usize];
    println!(
        "cycle_9_drives manual loop: median {} ns, p99 {} ns, p99.9 {} ns, max {} ns",
        p(0.5),
        p(0.99),
        p(0.999),
        samples[samples.len() - 1]
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
