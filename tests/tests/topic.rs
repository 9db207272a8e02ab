//! `touchplan topic list | echo | hz | pub` against a running pipeline (and against none).

use std::process::Output;
use std::time::{Duration, Instant};
use touchplan_ipc::json::JsonForm;
use touchplan_ipc::registry::TOPICS;
use touchplan_ipc::{JointState, SimControl, topics};
use touchplan_tests::{Pipeline, Sandbox};

fn topic(sb: &Sandbox, args: &[&str]) -> Output {
    let mut c = sb.command("touchplan");
    c.arg("topic").args(args);
    c.output().expect("run touchplan topic")
}

fn text(o: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn topic_list_echo_and_pub_over_the_registry() {
    let p = Pipeline::up("topic");

    // list: every registry topic, the pipeline's own live.
    let o = topic(&p.sb, &["list", "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let rows: serde_json::Value = serde_json::from_slice(&o.stdout).expect("list is JSON");
    let rows = rows.as_array().expect("array");
    assert_eq!(rows.len(), TOPICS.len());
    for t in TOPICS {
        let r = rows
            .iter()
            .find(|r| r["key"] == t.key)
            .unwrap_or_else(|| panic!("{} not listed", t.key));
        assert_eq!(r["name"], p.sb.namespace.join(t.suffix));
        assert_eq!(r["type"], t.type_name);
    }
    for live in [
        "joint_state",
        "process_data_out",
        "tactile",
        "contact_force",
        "joint_command",
        "planner_status",
        "heartbeat",
        "power_command",
    ] {
        let r = rows.iter().find(|r| r["key"] == live).expect("row");
        assert_eq!(r["exists"], true, "{live}: {r}");
        assert!(
            r["publishers"].as_u64().is_some_and(|n| n >= 1),
            "{live}: {r}"
        );
    }
    let o = topic(&p.sb, &["list"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("ethercat/joint_state"));

    // echo -n 3: three valid JSON joint states, one per line.
    let t0 = Instant::now();
    let o = topic(
        &p.sb,
        &["echo", "joint_state", "-n", "3", "--timeout", "20"],
    );
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 3, "{}", text(&o));
    let mut seqs = Vec::new();
    for l in &lines {
        let v: serde_json::Value = serde_json::from_str(l).expect("a JSON line");
        assert_eq!(v["count"], 9, "{v}");
        assert!(v["flags"].is_array(), "flags as names: {v}");
        assert!(v.get("pad").is_none());
        let js = JointState::from_json(&v).expect("a valid joint state");
        assert!(js.position[..9].iter().all(|q| q.is_finite()));
        seqs.push(js.header.seq);
    }
    assert!(seqs.windows(2).all(|w| w[1] > w[0]), "in order: {seqs:?}");
    println!("echo -n 3 took {:.2} s", t0.elapsed().as_secs_f64());

    // hz: one window with the 1 kHz rate's order of magnitude.
    let o = topic(&p.sb, &["hz", "joint_state", "--window", "0.5", "-n", "1"]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).trim()).expect("hz JSON");
    assert!(v["samples"].as_u64().is_some_and(|n| n > 100), "{v}");

    // pub: bad samples are refused, with the reason; nothing is sent.
    let sim = topics::SIM_CONTROL
        .subscriber(&p.node, &p.sb.namespace, 32)
        .expect("sim control subscriber");
    for (args, why) in [
        (
            vec!["pub", "sim_control", r#"{"op": "explode"}"#],
            "op: expected one of",
        ),
        (
            vec![
                "pub",
                "sim_control",
                r#"{"op": "clear_faults", "speed": 1}"#,
            ],
            "unknown field \"speed\"",
        ),
        (
            vec!["pub", "task_goal", r#"{"waypoints": [[0.5, "x", 1.0]]}"#],
            "waypoints[0][1]: expected a number",
        ),
        (
            vec!["pub", "task_goal", r#"{"max_speed": NaN}"#],
            "not JSON",
        ),
        (
            vec!["pub", "joint_command", r#"{"count": 9}"#],
            "published by the planner stage only",
        ),
    ] {
        let o = topic(&p.sb, &args);
        assert!(!o.status.success(), "{args:?} was accepted: {}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(why), "{args:?}: {why:?} not in {err}");
    }
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(
        sim.latest().expect("receive"),
        None,
        "a refused sample was sent"
    );

    // A good one arrives, header stamped (read while the publisher lingers: a sample goes with
    // its publisher's process).
    let mut c = p.sb.command("touchplan");
    c.args([
        "topic",
        "pub",
        "sim_control",
        r#"{"op": "clear_faults"}"#,
        "--linger",
        "2",
    ]);
    let mut child = c.spawn().expect("spawn touchplan topic pub");
    let got = touchplan_runtime::testing::until(Duration::from_secs(10), || {
        sim.latest().expect("receive")
    });
    let status = child.wait().expect("wait");
    assert!(status.success(), "touchplan topic pub: {status:?}");
    let got = got.expect("the published sim control arrives");
    assert_eq!(got.op, SimControl::CLEAR_FAULTS);
    assert!(got.header.t_produced_ns > 0);

    drop(sim);
    p.stop();
}

#[test]
fn echo_and_hz_fail_at_once_without_the_service() {
    let sb = Sandbox::new("topic-none");
    for args in [
        vec!["echo", "joint_state", "-n", "1"],
        vec!["hz", "joint_state", "-n", "1"],
    ] {
        let t0 = Instant::now();
        let o = topic(&sb, &args);
        let took = t0.elapsed();
        assert!(!o.status.success(), "{args:?}: {}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("does not exist") && err.contains("ethercat/joint_state"),
            "{args:?}: {err}"
        );
        assert!(took < Duration::from_secs(10), "{args:?} took {took:?}");
    }
    let o = topic(&sb, &["echo", "no_such_topic"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no topic \"no_such_topic\""));
}
