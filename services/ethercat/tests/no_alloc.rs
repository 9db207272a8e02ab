//! The cycle (CiA 402, deadline/hold, limits, scaling, JointState) allocates nothing.

use std::path::Path;
use touchplan_drive::{AxisInputs, AxisOutputs};
use touchplan_ethercat::config::EthercatConfig;
use touchplan_ethercat::cycle::{Cycle, CycleConfig, ExchangeStatus};
use touchplan_ethercat::pdo::ImageLayout;
use touchplan_ipc::{JointCommand, MAX_JOINTS};
use touchplan_runtime::alloc::CyclicAlloc;

#[global_allocator]
static ALLOC: CyclicAlloc = CyclicAlloc;

#[test]
fn the_cycle_allocates_nothing() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let cfg = EthercatConfig::load_with_base(root.join("config/ethercat/sim.toml"), &root)
        .expect("config");
    let limits = cfg.joint_limits().expect("limits");
    let mut cycle = Cycle::new(&CycleConfig::from_config(&cfg, &limits)).expect("cycle");
    let layout = ImageLayout::new(&cfg.drives);
    let n = cycle.len();
    let mut out = [AxisOutputs::default(); MAX_JOINTS];
    let mut inputs = [AxisInputs::default(); MAX_JOINTS];
    let mut image = [0u8; 64];
    let mut cmd = JointCommand {
        count: n as u32,
        mode: JointCommand::VELOCITY,
        ..Default::default()
    };
    let mut run = |k: u64, cycle: &mut Cycle| {
        // commands for 200 cycles, a NaN now and then, then 100 missing (hold), repeat
        let phase = k % 300;
        cmd.header.cycle = k - 1;
        for (i, v) in cmd.velocity[..n].iter_mut().enumerate() {
            *v = if phase.is_multiple_of(37) && i == 2 {
                f64::NAN
            } else {
                0.3 * ((k as f64) * 0.01 + i as f64).sin()
            };
        }
        let c = (phase < 200).then_some(&cmd);
        cycle.prepare(k, c, &mut out);
        for i in 0..n {
            // a drive that enables step by step and integrates the velocity
            let d = &mut inputs[i];
            d.statusword = match out[i].controlword {
                0x0006 => 0x0231,
                0x0007 => 0x0233,
                0x000F => 0x0237,
                _ => 0x0250,
            };
            d.velocity_actual = out[i].target_velocity;
            d.position_actual = d
                .position_actual
                .wrapping_add(out[i].target_velocity / 1000);
            layout.drive(i).encode_outputs(&out[i], &mut image);
            layout
                .drive(i)
                .decode_inputs(&image, &mut AxisInputs::default());
        }
        let js = cycle.finish(
            k,
            k * 1_000_000,
            &inputs[..n],
            ExchangeStatus {
                working_counter_ok: !k.is_multiple_of(101),
                powered: true,
            },
        );
        std::hint::black_box(js);
    };
    for k in 1..1000 {
        run(k, &mut cycle);
    }
    let before = CyclicAlloc::thread_allocations();
    for k in 1000..21_000 {
        run(k, &mut cycle);
    }
    let after = CyclicAlloc::thread_allocations();
    assert_eq!(
        after,
        before,
        "{} allocations in 20000 cycles",
        after - before
    );
    assert!(cycle.counters().holds > 0 && cycle.counters().rejected > 0);
    assert!(cycle.counters().bus_misses > 0);
}
