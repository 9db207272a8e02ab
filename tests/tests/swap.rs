//! Per-stage replacement: a launch file whose planner entry runs a different executable (the
//! example joint-space planner of examples/joint-planner) runs the pipeline, and the robot does
//! what that planner says.

use std::time::Duration;
use touchplan_ipc::testing::wait_for_running;
use touchplan_ipc::*;
use touchplan_tests::{Sandbox, until};

const STAGES: [&str; 5] = ["sim", "ethercat", "tactile", "filter", "planner"];

#[test]
fn a_different_planner_executable_runs_the_pipeline() {
    let mut sb = Sandbox::new("swap");
    let mut up = sb.command("touchplan");
    up.args(["up", "config/launch/example-joint-planner.toml"]);
    sb.spawn("supervisor", up);
    let node = sb.node("test");
    let all = wait_for_running(&node, &sb.namespace, &STAGES, Duration::from_secs(120))
        .expect("the pipeline did not reach Running");
    let planner_pid = all["planner"].pid;
    let exe = std::fs::read_link(format!("/proc/{planner_pid}/exe")).expect("planner exe");
    assert!(
        exe.to_string_lossy()
            .ends_with("touchplan-example-joint-planner"),
        "the planner stage runs {}",
        exe.display()
    );
    let joints = topics::JOINT_STATE
        .subscriber(&node, &sb.namespace, 16)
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
    drop((joints, node));
    let st = sb
        .terminate("supervisor", Duration::from_secs(10))
        .expect("supervisor did not stop");
    assert!(st.success(), "{st}");
    let left = sb.leftovers();
    assert!(left.is_empty(), "left behind: {left:#?}");
}
