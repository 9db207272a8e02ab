//! The running supervisor answers `touchplan status | restart | stop` over its iceoryx2
//! request-response service, tells systemd how it is (sd_notify: READY, WATCHDOG, STOPPING),
//! writes per-stage log files when told to, and refuses a start whose relay cannot be opened.

use std::os::unix::net::UnixDatagram;
use std::process::Output;
use std::time::{Duration, Instant};
use touchplan_runtime::testing::wait_for_running;
use touchplan_tests::{Sandbox, until};

const STAGES: [&str; 5] = ["sim", "ethercat", "tactile", "filter", "planner"];

fn touchplan(sb: &Sandbox, args: &[&str]) -> Output {
    sb.command("touchplan")
        .args(args)
        .output()
        .expect("run touchplan")
}

/// One row of `touchplan status --json`.
struct Row {
    stage: String,
    state: String,
    pid: u64,
    restarts: u64,
}

/// `touchplan status --json`: the rows, whether power is on, and the raw text.
fn status(sb: &Sandbox) -> (Vec<Row>, bool, String) {
    let out = touchplan(sb, &["status", "--json"]);
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "status failed: {text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(&text).expect("status --json is JSON");
    let rows = v["stages"]
        .as_array()
        .expect("stages")
        .iter()
        .map(|s| Row {
            stage: s["stage"].as_str().expect("stage").to_string(),
            state: s["state"].as_str().expect("state").to_string(),
            pid: s["pid"].as_u64().expect("pid"),
            restarts: s["restarts"].as_u64().expect("restarts"),
        })
        .collect();
    (rows, v["energized"].as_bool().expect("energized"), text)
}

fn notifications(sock: &UnixDatagram, seen: &mut Vec<String>) {
    let mut buf = [0u8; 4096];
    while let Ok(n) = sock.recv(&mut buf) {
        seen.push(String::from_utf8_lossy(&buf[..n]).to_string());
    }
}

#[test]
fn status_restart_and_stop_through_the_running_supervisor() {
    let mut sb = Sandbox::new("control");
    // A launch file that writes the planner's output to its own log file.
    let log_dir = sb.dir.join("log");
    let text = touchplan_tests::shipped_launch("config/launch/sim.toml")
        .replace(
            "dir = \"log\"",
            &format!("dir = {:?}", log_dir.display().to_string()),
        )
        .replace(
            "args = [\"--config\", \"config/planner/default.toml\"]",
            "args = [\"--config\", \"config/planner/default.toml\"]\nlog = \"file\"\nenv = { TOUCHPLAN_LOG = \"info\" }",
        );
    let launch = sb.dir.join("launch.toml");
    std::fs::write(&launch, text).expect("write launch");
    // systemd's side of sd_notify.
    let sock_path = sb.dir.join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).expect("bind notify socket");
    sock.set_nonblocking(true).expect("nonblocking");
    let mut seen = Vec::new();

    let mut up = sb.command("touchplan");
    up.arg("up")
        .arg(&launch)
        .env("NOTIFY_SOCKET", &sock_path)
        .env("WATCHDOG_USEC", "200000");
    let sup_pid = sb.spawn("supervisor", up);
    let node = sb.node("test");
    wait_for_running(&node, &sb.namespace, &STAGES, Duration::from_secs(120))
        .expect("the pipeline did not reach Running");
    let ready = until(Duration::from_secs(10), || {
        notifications(&sock, &mut seen);
        seen.iter().any(|m| m.starts_with("READY=1")).then_some(())
    });
    assert!(ready.is_some(), "no READY=1: {seen:?}");
    let watchdog = until(Duration::from_secs(5), || {
        notifications(&sock, &mut seen);
        (seen.iter().filter(|m| *m == "WATCHDOG=1").count() >= 2).then_some(())
    });
    assert!(watchdog.is_some(), "no WATCHDOG=1 pings: {seen:?}");

    // status: every stage with a pid, power on.
    let (stages, energized, raw) = status(&sb);
    let names: Vec<_> = stages.iter().map(|s| s.stage.as_str()).collect();
    assert_eq!(names, STAGES, "{raw}");
    assert!(stages.iter().all(|s| s.pid > 0 && s.restarts == 0), "{raw}");
    assert!(energized, "power is off: {raw}");
    assert!(
        raw.contains(&format!("\"supervisor_pid\":{sup_pid}")),
        "{raw}"
    );
    let table = touchplan(&sb, &["status"]);
    let table = String::from_utf8_lossy(&table.stdout);
    assert!(
        table.contains("planner") && table.contains("power ON"),
        "{table}"
    );

    // restart of an unknown and of a critical stage: refused with a reason.
    let out = touchplan(&sb, &["restart", "nope"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("no stage \"nope\""),
        "{err}"
    );
    let out = touchplan(&sb, &["restart", "ethercat"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("critical"), "{err}");

    // restart planner: a new instance, counted, the pipeline runs again.
    let old = stages
        .iter()
        .find(|s| s.stage == "planner")
        .expect("planner")
        .pid;
    let out = touchplan(&sb, &["restart", "planner"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let t0 = Instant::now();
    let new = until(Duration::from_secs(20), || {
        let (stages, _, _) = status(&sb);
        stages
            .into_iter()
            .find(|s| s.stage == "planner" && s.pid != old && s.pid > 0 && s.state == "running")
    })
    .expect("the planner was not restarted");
    eprintln!(
        "touchplan restart planner: new pid {} running after {:?}",
        new.pid,
        t0.elapsed()
    );
    assert_eq!(new.restarts, 1, "restart not counted");

    // The planner's output went to its own file, one start marker per instance (the running
    // one, and the restarted one or the warm standby that was promoted).
    let log = std::fs::read_to_string(log_dir.join("planner.log")).expect("planner.log");
    assert!(
        log.matches("touchplan: starting stage planner").count() >= 2,
        "{log}"
    );
    assert!(log.contains("planner stage ready"), "{log}");

    // stop: the supervisor ends (exit 0), every stage with it, no files left.
    let pids: Vec<u64> = status(&sb).0.iter().map(|s| s.pid).collect();
    let out = touchplan(&sb, &["stop"]);
    assert!(
        out.status.success(),
        "stop: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let st = sb
        .terminate("supervisor", Duration::from_secs(5))
        .expect("supervisor still running after touchplan stop");
    assert!(st.success(), "supervisor exit {st}");
    for pid in pids {
        // SAFETY: signal 0 only checks for existence.
        assert!(
            unsafe { libc::kill(pid as i32, 0) } != 0,
            "pid {pid} survived"
        );
    }
    notifications(&sock, &mut seen);
    assert!(
        seen.iter().any(|m| m.starts_with("STOPPING=1")),
        "no STOPPING=1: {seen:?}"
    );
    drop(node);
    let left = sb.leftovers();
    assert!(left.is_empty(), "left behind: {left:#?}");
}

#[test]
fn a_relay_that_cannot_be_opened_stops_the_start() {
    let sb = Sandbox::new("gpio");
    let launch = sb.dir.join("gpio.toml");
    std::fs::write(
        &launch,
        r#"
[power]
relay = "gpio"
[power.gpio]
chip = "/dev/gpiochip-does-not-exist"
line = 17

[[stage]]
name = "sim"
command = "touchplan-sim"
"#,
    )
    .expect("write launch");
    let t0 = Instant::now();
    let out = sb
        .command("touchplan")
        .arg("up")
        .arg(&launch)
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "started without a relay: {err}");
    assert!(
        err.contains("power.gpio") && err.contains("/dev/gpiochip-does-not-exist"),
        "unclear error: {err}"
    );
    assert!(!err.contains("starting"), "a stage was started: {err}");
    eprintln!("refused in {:?}", t0.elapsed());
    let left = sb.leftovers();
    assert!(left.is_empty(), "left behind: {left:#?}");
}

#[test]
fn status_without_a_supervisor_says_so() {
    let sb = Sandbox::new("nosup");
    let out = touchplan(&sb, &["status"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("no supervisor serves namespace"), "{err}");
}
