//! The step allocates nothing after warm-up (counting allocator of touchplan-ipc).

mod common;

use common::*;
use touchplan_ipc::SimControl;
use touchplan_runtime::alloc::CyclicAlloc;
use touchplan_sim::Sim;
use touchplan_sim::drive::{cw, mode};

#[global_allocator]
static ALLOC: CyclicAlloc = CyclicAlloc;

#[test]
fn ten_thousand_steps_allocate_nothing() {
    // one module (the default scene), then two modules with their bands (the two-contact scene)
    let two = {
        let mut c = touchplan_sim::SimConfig::load_with_base(
            std::path::Path::new(ROOT)
                .join("config/experiments/elastic_band/two_contacts/sim.toml"),
            ROOT,
        )
        .expect("two-contact config");
        c.file.power.mode = touchplan_sim::PowerMode::AlwaysOn;
        c
    };
    for (cfg, min_frames) in [(always_on(), 4000), (two, 8000)] {
        steps_allocate_nothing(cfg, min_frames);
    }
}

fn steps_allocate_nothing(mut cfg: touchplan_sim::SimConfig, min_frames: usize) {
    cfg.file.faults.can_drop = 0.1;
    cfg.file.faults.can_corrupt = 0.1;
    let mut sim = Sim::new(&cfg, 1).expect("sim");
    let n = sim.drive_count();
    let mut cycle = 1;
    enable(&mut sim, &mut cycle);
    let mut out = request(cycle, n, cw::ENABLE_OPERATION, mode::CSV);
    for i in 0..n {
        out.drives[i].target_velocity =
            (0.05 * sim.drive(i).expect("drive").params().counts_per_unit) as i32;
    }
    for _ in 0..100 {
        out.header.cycle = cycle;
        sim.step(&out, cycle * MS);
        cycle += 1;
    }
    let force = SimControl {
        op: SimControl::COVER_FORCE,
        value: [1.0, 2.0, 0.0, 0.05, 0.0, 0.0],
        ..Default::default()
    };
    let before = CyclicAlloc::thread_allocations();
    let mut frames = 0;
    for k in 0..10_000u64 {
        out.header.cycle = cycle;
        if k == 5000 {
            sim.control(&force).expect("force");
        }
        let (a, can) = sim.step(&out, cycle * MS);
        frames += can.frames().len();
        assert_eq!(a.header.cycle, cycle);
        cycle += 1;
    }
    let after = CyclicAlloc::thread_allocations();
    assert_eq!(before, after, "allocations in the step");
    assert!(frames > min_frames, "{frames} frames");
}
