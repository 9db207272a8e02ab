//! Supervision: a stopped (SIGSTOP) stage is detected through its silent heartbeat, killed and
//! restarted, and the pipeline runs again; a stage that crashes at start every time is restarted
//! up to its limit, then the supervisor cuts power and gives up with a clear report.

use std::collections::HashMap;
use std::time::{Duration, Instant};
use touchplan_ipc::testing::wait_for_running;
use touchplan_ipc::*;
use touchplan_tests::{Sandbox, repo_root, until};

const STAGES: [&str; 5] = ["sim", "ethercat", "tactile", "filter", "planner"];

fn beats(node: &IoxNode, ns: &Namespace) -> Subscriber<Heartbeat> {
    topics::HEARTBEAT.subscriber(node, ns, 256).expect("hb")
}

fn running(last: &HashMap<String, Heartbeat>, stage: &str) -> Option<u32> {
    last.get(stage)
        .filter(|b| {
            matches!(
                StageState::from_code(b.state),
                Some(StageState::Running | StageState::Degraded)
            )
        })
        .map(|b| b.pid)
}

#[test]
fn a_stopped_stage_is_killed_and_restarted() {
    let mut sb = Sandbox::new("sigstop");
    let mut up = sb.command("touchplan");
    up.args(["up", "config/launch/sim.toml"]);
    sb.spawn("supervisor", up);
    let node = sb.node("test");
    let hb = beats(&node, &sb.namespace);
    let mut last: HashMap<String, Heartbeat> = HashMap::new();
    let drain = |last: &mut HashMap<String, Heartbeat>| {
        hb.for_each(|b| {
            last.insert(b.stage_name().to_string(), *b);
        })
        .expect("rx");
    };
    let all = wait_for_running(&node, &sb.namespace, &STAGES, Duration::from_secs(120))
        .expect("the pipeline did not reach Running");
    let old = running(&all, "filter").expect("filter pid");

    // SAFETY: stopping our grandchild (the filter stage).
    unsafe { libc::kill(old as i32, libc::SIGSTOP) };
    let t0 = Instant::now();
    let new = until(Duration::from_secs(20), || {
        drain(&mut last);
        running(&last, "filter").filter(|pid| *pid != old)
    })
    .expect("the stopped filter was not replaced");
    eprintln!(
        "SIGSTOP of filter (pid {old}) -> new filter (pid {new}) Running after {:?}",
        t0.elapsed()
    );
    // SAFETY: signal 0 checks existence only.
    assert!(
        until(Duration::from_secs(5), || (unsafe {
            libc::kill(old as i32, 0)
        } != 0)
            .then_some(()))
        .is_some(),
        "the stopped instance was not killed"
    );
    // The pipeline runs again: the planner's commands reach the drives.
    let joints = topics::JOINT_STATE
        .subscriber(&node, &sb.namespace, 16)
        .expect("js");
    let js = until(Duration::from_secs(10), || {
        joints
            .latest()
            .expect("rx")
            .filter(|js| js.flags & JointState::HOLDING == 0 && js.cmd_cycle + 3 >= js.header.cycle)
    });
    assert!(js.is_some(), "commands did not return after the restart");
}

#[test]
fn a_stage_that_always_crashes_is_given_up_and_power_is_cut() {
    let sb = Sandbox::new("crashloop");
    let launch = sb.dir.join("crash.toml");
    std::fs::write(
        &launch,
        r#"
[power]
timeout_ms = 50
refresh_ms = 10

[[stage]]
name = "sim"
command = "touchplan-sim"
args = ["--config", "config/sim/default.toml"]

[[stage]]
name = "broken"
command = "/bin/false"
max_restarts = 3
restart_window_s = 30.0
backoff_ms = 5
"#,
    )
    .expect("write launch");
    let node = sb.node("test");
    let relay = topics::RELAY_STATE
        .subscriber(&node, &sb.namespace, 16)
        .expect("relay");
    let mut up = sb.command("touchplan");
    up.arg("up").arg(&launch).current_dir(repo_root());
    up.stderr(std::process::Stdio::piped());
    let out = up.output().expect("run touchplan up");
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "touchplan up succeeded with a broken stage"
    );
    assert!(
        log.contains("stage broken failed again") && log.contains("after 3 restarts"),
        "no clear report:\n{log}"
    );
    assert_eq!(log.matches("restarting").count(), 3, "restarts:\n{log}");
    // The relay was never energized.
    let mut energized = false;
    relay
        .for_each(|r| energized |= r.energized != 0)
        .expect("rx");
    assert!(!energized, "power was on");
    drop(relay);
    drop(node);
    let left = sb.leftovers();
    assert!(left.is_empty(), "left behind: {left:#?}");
}

#[test]
fn kill_9_of_the_planner_restarts_it_while_the_robot_is_held() {
    let mut sb = Sandbox::new("kill9");
    let mut up = sb.command("touchplan");
    up.args(["up", "config/launch/sim.toml"]);
    sb.spawn("supervisor", up);
    let node = sb.node("test");
    let all = wait_for_running(&node, &sb.namespace, &STAGES, Duration::from_secs(120))
        .expect("the pipeline did not reach Running");
    let old = running(&all, "planner").expect("planner pid");
    let commands = topics::JOINT_COMMAND
        .subscriber(&node, &sb.namespace, 16)
        .expect("cmd");
    let joints = topics::JOINT_STATE
        .subscriber(&node, &sb.namespace, 16)
        .expect("js");
    std::thread::sleep(Duration::from_millis(200));
    let mut last_seq = 0;
    commands.for_each(|c| last_seq = c.header.seq).expect("rx");
    let mut peak_before: f64 = 0.0;
    joints
        .for_each(|js| {
            for v in &js.velocity[..js.count as usize] {
                peak_before = peak_before.max(v.abs());
            }
        })
        .expect("rx");

    // SAFETY: killing our grandchild (the planner stage).
    unsafe { libc::kill(old as i32, libc::SIGKILL) };
    let t0 = Instant::now();
    let mut peak_during: f64 = 0.0;
    let first = until(Duration::from_secs(20), || {
        joints
            .for_each(|js| {
                for v in &js.velocity[..js.count as usize] {
                    peak_during = peak_during.max(v.abs());
                }
            })
            .expect("rx");
        let mut restarted = None;
        commands
            .for_each(|c| {
                if c.header.seq < last_seq && restarted.is_none() {
                    restarted = Some(t0.elapsed());
                }
                last_seq = c.header.seq;
            })
            .expect("rx");
        restarted
    })
    .expect("no command from a new planner");
    eprintln!(
        "kill -9 planner -> first command of the new planner after {first:?}; peak joint speed before {peak_before:.4}, while away {peak_during:.4}"
    );
    assert!(
        peak_during <= peak_before + 1e-6,
        "velocity spike while the planner was away: {peak_during} > {peak_before}"
    );
    let left_pid = until(Duration::from_secs(5), || {
        // SAFETY: signal 0 checks existence only.
        (unsafe { libc::kill(old as i32, 0) } != 0).then_some(())
    });
    assert!(left_pid.is_some());
}
