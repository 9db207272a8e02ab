//! The default pipeline under the supervisor: `touchplan up config/launch/sim.toml` brings every
//! stage to Running, the robot follows a task-space goal, and stopping the supervisor ends every
//! process and leaves no iceoryx2 or /dev/shm files behind.

use nalgebra::Vector3;
use std::collections::HashMap;
use std::time::Duration;
use touchplan_ipc::*;
use touchplan_runtime::testing::wait_for_running;
use touchplan_tests::{Sandbox, until};

const STAGES: [&str; 5] = ["sim", "ethercat", "tactile", "filter", "planner"];

fn pid_alive(pid: u32) -> bool {
    // SAFETY: signal 0 only checks for existence.
    unsafe { libc::kill(pid as i32, 0) == 0 }
}

#[test]
fn touchplan_up_runs_the_pipeline_and_stop_leaves_nothing() {
    let mut sb = Sandbox::new("pipeline");
    let mut up = sb.command("touchplan");
    up.args(["up", "config/launch/sim.toml"]);
    sb.spawn("supervisor", up);

    let pids: HashMap<String, u32>;
    {
        let node = sb.node("test");
        let last = wait_for_running(&node, &sb.namespace, &STAGES, Duration::from_secs(120))
            .expect("not every stage reached Running");
        pids = last.iter().map(|(k, b)| (k.clone(), b.pid)).collect();

        // The robot follows a goal 6 cm away from where the end effector is.
        let status = topics::PLANNER_STATUS
            .subscriber(&node, &sb.namespace, 16)
            .expect("status");
        let joints = topics::JOINT_STATE
            .subscriber(&node, &sb.namespace, 16)
            .expect("js");
        let s0 = until(Duration::from_secs(10), || status.latest().expect("rx")).expect("status");
        // Power comes on once every stage is Ready; then the drives are enabled.
        let q0 = until(Duration::from_secs(20), || {
            joints.latest().expect("rx").filter(|js| {
                js.flags & JointState::POWERED != 0 && js.flags & JointState::ENABLED != 0
            })
        })
        .expect("the relay was not energized or the drives not enabled");
        let w0 = Vector3::from(s0.w);
        let goal = w0 + Vector3::new(0.0, 0.06, 0.0);
        let mut g = TaskGoal {
            goal_id: 1,
            count: 1,
            max_speed: 0.1,
            ..Default::default()
        };
        g.waypoints[0] = goal.into();
        let mut goals = topics::TASK_GOAL
            .publisher(&node, &sb.namespace)
            .expect("goal pub");
        goals.send(g).expect("send goal");
        let reached = until(Duration::from_secs(20), || {
            let s = status.latest().expect("rx")?;
            ((Vector3::from(s.w) - goal).norm() < 0.005).then_some(s)
        });
        let q1 = joints.latest().expect("rx").expect("js");
        let moved: f64 = (0..q1.count as usize)
            .map(|i| (q1.position[i] - q0.position[i]).abs())
            .sum();
        assert!(moved > 1e-3, "the joints did not move ({moved})");
        assert!(reached.is_some(), "the end effector did not reach the goal");
    }

    // Stop: SIGTERM to the supervisor ends it and every stage; nothing is left behind.
    let status = sb
        .terminate("supervisor", Duration::from_secs(20))
        .expect("the supervisor did not stop");
    assert!(status.success(), "supervisor exit {status:?}");
    for (name, pid) in &pids {
        assert!(
            until(Duration::from_secs(5), || (!pid_alive(*pid)).then_some(())).is_some(),
            "stage {name} (pid {pid}) outlived the supervisor"
        );
    }
    let left = sb.leftovers();
    assert!(left.is_empty(), "left behind: {left:#?}");
}
