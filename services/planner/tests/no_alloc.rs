//! A planner step allocates nothing after start-up (counting global allocator). One test
//! function only, so no other test allocates concurrently in this binary.
#![allow(clippy::unwrap_used)]

mod common;

use common::{Plane, Sim, link4, nullspace_geometry, q_test};
use nalgebra::Vector3;
use touchplan_planner::PlannerConfig;
use touchplan_runtime::alloc::CyclicAlloc;

// Counts every allocation request per thread (the test harness allocates on others).
#[global_allocator]
static GLOBAL: CyclicAlloc = CyclicAlloc;

#[test]
fn planner_step_does_not_allocate() {
    for kind in [
        "baseline",
        "gradient",
        "nullspace",
        "taskspace",
        "jointspace",
        "combined",
    ] {
        // default config (joint limits, velocity scaling) plus collision costs
        let cfg = PlannerConfig::from_toml_str(
            &format!(
                "controller = \"{kind}\"\n[[costs.bodies]]\nlink = \"link4\"\na = [0.0, 0.0, 0.0]\nb = [0.35, 0.0, 0.0]\nradius = 0.05\n\
                 [[scene.spheres]]\ncenter = [0.3, 0.5, 1.1]\nradius = 0.1\n"
            ),
            "t",
        )
        .unwrap();
        let mut cfg = cfg;
        // the stiffness estimate in the gains and the sensor's contact point (eq. (7)) too
        cfg.stiffness.use_for_gains = true;
        cfg.contacts[0].point_from_sensor = true;
        let q = q_test();
        let mut sim = Sim::new(&cfg, q);
        sim.input.contacts[0].sensor_point = Some(Vector3::new(0.02, 0.0, 0.05));
        sim.filter_threshold = Some(2.0);
        let (n, _, d, _) = nullspace_geometry(&sim.chain, &q);
        let link = link4(&sim.chain);
        let rp = sim.contact_point(&link);
        sim.add_plane(
            0,
            link,
            Plane {
                p0: rp - n * 0.01,
                n,
                c: 60.0,
            },
        );
        let w0 = sim
            .chain
            .forward(&q)
            .point(&sim.chain.tip(), &Vector3::zeros());
        sim.planner.set_goal(w0 - d * 0.2).unwrap();
        for _ in 0..10 {
            sim.step();
        }
        let before = CyclicAlloc::thread_allocations();
        let mut contact_steps = 0;
        for _ in 0..4000 {
            // the Sim helper itself allocates nothing per step
            let rec = sim.step();
            contact_steps += usize::from(rec.force > 2.0);
        }
        // replanning at run time does not allocate either
        sim.planner.set_goal(w0).unwrap();
        let after = CyclicAlloc::thread_allocations();
        assert_eq!(after - before, 0, "{kind}: {} allocations", after - before);
        assert!(
            contact_steps > 100,
            "{kind}: the contact path ran ({contact_steps} steps)"
        );
    }
}
