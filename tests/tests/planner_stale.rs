//! The planner stage without tactile data: sim + ethercat + planner, no tactile or filter stage.
//! The planner steps every cycle anyway, keeps its trajectory, flags CONTACT_STALE and invents
//! no force; the ethercat stage applies its commands (no deadline hold).

use std::time::Duration;
use touchplan_ipc::*;
use touchplan_tests::{Sandbox, until};

#[test]
fn without_contact_data_the_planner_keeps_the_trajectory_and_flags_it() {
    let mut sb = Sandbox::new("stale");
    let mut sim = sb.command("touchplan-sim");
    sim.args(["--power", "always-on"]);
    sb.spawn("sim", sim);
    sb.spawn("ethercat", sb.command("touchplan-ethercat"));
    sb.spawn("planner", sb.command("touchplan-planner"));
    let node = sb.node("test");
    let status = topics::PLANNER_STATUS
        .subscriber(&node, &sb.namespace, 16)
        .expect("status");
    let joints = topics::JOINT_STATE
        .subscriber(&node, &sb.namespace, 16)
        .expect("js");

    let s = until(Duration::from_secs(60), || {
        status
            .latest()
            .expect("rx")
            .filter(|s| s.header.cycle > 200)
    })
    .expect("no planner status");
    assert!(
        s.flags & PlannerStatus::CONTACT_STALE != 0,
        "not flagged: {s:?}"
    );
    assert_eq!(s.active_contacts, 0, "a force was invented: {s:?}");
    assert!(s.force.iter().all(|f| *f == 0.0), "{s:?}");
    assert!(
        s.task_error.is_finite() && s.task_error < 1e-3,
        "left the trajectory: {s:?}"
    );
    // Its commands are applied: the ethercat stage is not holding.
    let js = until(Duration::from_secs(10), || {
        joints
            .latest()
            .expect("rx")
            .filter(|js| js.cmd_cycle > 0 && js.flags & JointState::ENABLED != 0)
    })
    .expect("no command applied");
    assert_eq!(js.flags & JointState::HOLDING, 0, "{js:?}");
}
