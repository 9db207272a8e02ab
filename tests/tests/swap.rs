//! Per-stage replacement: a launch file whose planner entry runs a different executable (the
//! example joint-space planner of examples/joint-planner) runs the pipeline, and the robot does
//! what that planner says.

use std::time::Duration;
use touchplan_ipc::*;
use touchplan_tests::{Pipeline, STAGES, Sandbox, until};

#[test]
fn a_different_planner_executable_runs_the_pipeline() {
    let p = Pipeline::launch(
        Sandbox::new("swap"),
        "config/launch/example-joint-planner.toml",
        &STAGES,
    );
    let planner_pid = p.pid("planner");
    let exe = std::fs::read_link(format!("/proc/{planner_pid}/exe")).expect("planner exe");
    assert!(
        exe.to_string_lossy()
            .ends_with("touchplan-example-joint-planner"),
        "the planner stage runs {}",
        exe.display()
    );
    let joints = topics::JOINT_STATE
        .subscriber(&p.node, &p.sb.namespace, 16)
        .expect("js");
    let powered = |js: &JointState| {
        js.flags & JointState::POWERED != 0 && js.flags & JointState::ENABLED != 0
    };
    let q0 = until(Duration::from_secs(20), || {
        joints.latest().expect("rx").filter(powered)
    })
    .expect("power never came on");
    // The example moves joint 2 by +0.2 rad from where it started (gain 2/s, 0.2 rad/s).
    let moved = until(Duration::from_secs(15), || {
        joints
            .latest()
            .expect("rx")
            .filter(|js| js.position[2] - q0.position[2] > 0.1)
    });
    let last = joints.latest().expect("rx").unwrap_or(q0);
    assert!(
        moved.is_some(),
        "joint 2 did not follow the example planner: {} -> {}",
        q0.position[2],
        last.position[2]
    );
    // The other joints held.
    for i in (0..q0.count as usize).filter(|&i| i != 2) {
        assert!(
            (last.position[i] - q0.position[i]).abs() < 0.02,
            "joint {i} moved: {} -> {}",
            q0.position[i],
            last.position[i]
        );
    }
    drop(joints);
    // Clean stop, nothing left, and the invariants held with a planner of the user's.
    let inv = p.stop();
    eprintln!("{}", inv.summary());
}
