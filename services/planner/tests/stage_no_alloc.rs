//! The planner stage's step (`touchplan_planner::stage::PlannerStage`, what the binary runs per
//! cycle: contact inputs, planner step, goal bookkeeping, command and status) allocates
//! nothing, with contacts, stale cycles and a goal offered at run time (counting allocator).

use std::path::Path;
use touchplan_ipc::{Contact, ContactForce, JointState, TaskGoal};
use touchplan_kinematics::Chain;
use touchplan_planner::active_goal::Offer;
use touchplan_planner::goal::GoalLimits;
use touchplan_planner::stage::{PlannerInputs, PlannerOutputs, PlannerStage};
use touchplan_planner::{Planner, PlannerConfig};
use touchplan_runtime::alloc::CyclicAlloc;
use touchplan_runtime::cycle::{CycleStep, CycleTime};

#[global_allocator]
static GLOBAL: CyclicAlloc = CyclicAlloc;

#[test]
fn a_planner_stage_step_allocates_nothing() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
    let config =
        PlannerConfig::load(&dir.join("experiments/elastic_band/feedback.toml")).expect("config");
    let chain =
        Chain::from_urdf_file(&dir.join("robot/crops9.urdf"), "base_link", "tool0").expect("model");
    let limits = GoalLimits::of(&chain, &config);
    let q0 = chain.mid_configuration();
    let dof = chain.dof();
    let planner = Planner::new(chain, &config).expect("planner");
    let mut stage = PlannerStage::new(planner, limits, &config);
    let mut inputs = PlannerInputs::default();
    let mut out = PlannerOutputs::default();
    let mut js = JointState {
        count: dof as u32,
        ..Default::default()
    };
    for i in 0..dof {
        js.position[i] = q0[i];
    }
    let mut contact_steps = 0;
    let mut stale_steps = 0;
    // perfect drives: the measured state is the commanded one
    let mut run = |k: u64, stage: &mut PlannerStage, js: &mut JointState| {
        js.header.cycle = k;
        js.header.t_cycle_ns = k * 1_000_000;
        inputs.joint_state = *js;
        inputs.contacts = if k % 50 == 7 {
            None // the filter missed this cycle
        } else {
            let mut cf = ContactForce {
                count: 1,
                ..Default::default()
            };
            cf.header.cycle = k;
            cf.contacts[0].flags = Contact::VALID;
            cf.contacts[0].force_p = [0.0, 3.0 + (k % 11) as f64 * 0.1, 0.5];
            cf.contacts[0].source_t_ns = k * 1_000_000 - 200_000;
            Some(cf)
        };
        stage.step(CycleTime::of_cycle(k, 1_000_000), &inputs, &mut out);
        let cmd = out.command.expect("a command");
        for i in 0..dof {
            js.position[i] += cmd.velocity[i] * 1e-3;
            js.velocity[i] = cmd.velocity[i];
        }
        let st = out.status.expect("a status");
        contact_steps += usize::from(st.active_contacts > 0);
        stale_steps += usize::from(out.stale);
        let o = out.planner.expect("the output");
        (o.q_dot.norm(), o.w)
    };
    let mut w0 = nalgebra::Vector3::zeros();
    for k in 1..100 {
        w0 = std::hint::black_box(run(k, &mut stage, &mut js)).1;
    }
    let mut g = TaskGoal {
        goal_id: 1,
        count: 2,
        ..Default::default()
    };
    g.waypoints[0] = [w0.x, w0.y, w0.z - 0.03];
    g.waypoints[1] = [w0.x + 0.02, w0.y, w0.z - 0.03];
    g.durations[0] = 1.0;
    g.durations[1] = 1.0;
    g.header.t_produced_ns = 1;
    // The counter sees allocations (so the zero below means something).
    let probe = CyclicAlloc::thread_allocations();
    std::hint::black_box(vec![1u8; 16]);
    assert!(CyclicAlloc::thread_allocations() > probe);

    let before = CyclicAlloc::thread_allocations();
    // a goal at run time (accepted: no allocation on that path either)
    assert!(matches!(stage.offer(&g), Offer::Accepted(2)));
    let change = stage.take_goal_change();
    let mut acc = 0.0;
    for k in 100..3100 {
        acc += run(k, &mut stage, &mut js).0;
    }
    let after = CyclicAlloc::thread_allocations();
    std::hint::black_box((acc, change));
    assert_eq!(after - before, 0, "allocations in 3000 planner stage steps");
    assert!(
        contact_steps > 1000,
        "the contact path ran ({contact_steps} steps)"
    );
    assert!(stale_steps >= 60, "stale steps ran ({stale_steps})");
    assert_eq!(stage.goals().active().goal.goal_id, 1);
}
