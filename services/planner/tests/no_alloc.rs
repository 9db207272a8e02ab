//! A planner step allocates nothing after start-up (counting global allocator). One test
//! function only, so no other test allocates concurrently in this binary.
#![allow(clippy::unwrap_used)]

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use common::{Plane, Sim, link4, nullspace_geometry, q_test};
use nalgebra::Vector3;
use touchplan_planner::PlannerConfig;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Count only on the test's own thread (the test harness allocates on others).
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if COUNTING.with(|c| c.get()) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
        let q = q_test();
        let mut sim = Sim::new(&cfg, q);
        sim.threshold_applied = false;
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
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        COUNTING.with(|c| c.set(true));
        let mut contact_steps = 0;
        for _ in 0..4000 {
            // the Sim helper itself allocates nothing per step
            let rec = sim.step();
            contact_steps += usize::from(rec.force > 2.0);
        }
        // replanning at run time does not allocate either
        sim.planner.set_goal(w0).unwrap();
        COUNTING.with(|c| c.set(false));
        let after = ALLOCATIONS.load(Ordering::Relaxed);
        assert_eq!(after - before, 0, "{kind}: {} allocations", after - before);
        assert!(
            contact_steps > 100,
            "{kind}: the contact path ran ({contact_steps} steps)"
        );
    }
}
