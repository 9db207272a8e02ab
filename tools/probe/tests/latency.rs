//! `touchplan-probe latency` against a real pipeline (`touchplan up config/launch/sim.toml`) in a
//! sandbox of its own: the rates are about what the stages run at, every hop is matched more
//! than a thousand times, percentiles are ordered and every process's RSS is reported. No
//! absolute latency is asserted.

use std::time::Duration;
use touchplan_runtime::testing::wait_for_running;
use touchplan_tests::Sandbox;

const PROCESSES: [&str; 6] = [
    "sim",
    "ethercat",
    "tactile",
    "filter",
    "planner",
    "supervisor",
];

#[test]
fn latency_observes_the_default_pipeline() {
    let mut sb = Sandbox::new("probe-latency");
    let mut up = sb.command("touchplan");
    // A bound in case everything else fails; the test stops it itself.
    up.args(["up", "config/launch/sim.toml", "--duration", "60"]);
    sb.spawn("supervisor", up);
    {
        let node = sb.node("test");
        wait_for_running(&node, &sb.namespace, &PROCESSES, Duration::from_secs(120))
            .expect("not every stage reached Running");
    }

    let mut probe =
        touchplan_runtime::testing::Sandbox::command(&sb, env!("CARGO_BIN_EXE_touchplan-probe"));
    probe.args(["latency", "--duration", "3", "--json", "--quiet"]);
    let out = probe.output().expect("run touchplan-probe latency");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "latency failed: {stderr}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&out.stdout)));
    let st = sb.terminate("supervisor", Duration::from_secs(20));
    assert!(st.is_some_and(|s| s.success()), "supervisor exit {st:?}");

    assert_eq!(v["namespace"], sb.namespace.as_str());
    assert_eq!(v["headline"], "cycle_start->joint_command");
    assert_eq!(v["applied_source"], "process_data_out");
    let duration = v["duration_s"].as_f64().expect("duration_s");
    assert!((2.9..10.0).contains(&duration), "{duration}");

    // Rates: 1 kHz topics and the 250 Hz tactile samples (wide bounds: a loaded 2-core VM).
    let topics = v["topics"].as_array().expect("topics");
    let rate = |name: &str| {
        topics
            .iter()
            .find(|t| t["name"] == name)
            .and_then(|t| t["rate_hz"].as_f64())
            .unwrap_or_else(|| panic!("no rate for {name}: {topics:?}"))
    };
    for t in [
        "joint_state",
        "process_data_out",
        "process_data_in",
        "contact_force",
        "joint_command",
        "planner_status",
    ] {
        let r = rate(t);
        assert!((500.0..1500.0).contains(&r), "{t}: {r} Hz");
    }
    let r = rate("tactile");
    assert!((125.0..500.0).contains(&r), "tactile: {r} Hz");
    assert!(
        rate("heartbeat") > 6.0 * 50.0,
        "heartbeat: {} Hz",
        rate("heartbeat")
    );

    // Every hop and end-to-end latency is matched often, with ordered percentiles.
    let check = |l: &serde_json::Value| {
        let name = l["name"].as_str().expect("name");
        let count = l["count"].as_u64().expect("count");
        assert!(count > 1000, "{name}: only {count} matched samples");
        let g = |k: &str| l[k].as_f64().unwrap_or_else(|| panic!("{name}.{k}: {l}"));
        let (p50, p99, p999, max) = (g("p50_us"), g("p99_us"), g("p999_us"), g("max_us"));
        assert!(
            p50 >= 0.0 && p50 <= p99 && p99 <= p999 && p999 <= max,
            "{name}: {l}"
        );
    };
    let hops = v["hops"].as_array().expect("hops");
    assert_eq!(hops.len(), 6);
    hops.iter().for_each(check);
    let e2e = v["end_to_end"].as_array().expect("end_to_end");
    assert_eq!(e2e.len(), 4);
    e2e.iter().for_each(check);
    // The chain adds up: the headline is at least its first hop.
    let p50 = |arr: &Vec<serde_json::Value>, name: &str| {
        arr.iter()
            .find(|l| l["name"] == name)
            .and_then(|l| l["p50_us"].as_f64())
            .expect(name)
    };
    assert!(p50(e2e, "cycle_start->joint_command") >= p50(e2e, "cycle_start->joint_state"));
    assert!(p50(e2e, "cycle_start->applied") >= p50(e2e, "cycle_start->joint_command"));

    let commands = &v["commands"];
    assert!(
        commands["applied_next_cycle"].as_u64().expect("applied") > 1000,
        "{commands}"
    );

    // Every process reports, with its RSS.
    let stages = v["stages"].as_array().expect("stages");
    for p in PROCESSES {
        let s = stages
            .iter()
            .find(|s| s["name"] == p)
            .unwrap_or_else(|| panic!("no stage {p}: {stages:?}"));
        assert!(s["pid"].as_u64().is_some_and(|pid| pid > 0), "{s}");
        let rss = s["rss_kib"].as_u64().unwrap_or(0);
        assert!(rss > 100, "{p}: RSS {rss} KiB");
        assert!(s["cycles"].as_u64().is_some(), "{s}");
        assert!(s["deadline_misses"].as_u64().is_some(), "{s}");
    }
    assert!(v["deadline_misses"]["joint_state"].as_u64().is_some());
}

#[test]
fn latency_without_a_pipeline_fails_clearly() {
    let sb = touchplan_runtime::testing::Sandbox::new("probe-latency-none");
    let mut probe = sb.command(env!("CARGO_BIN_EXE_touchplan-probe"));
    probe.args(["latency", "--duration", "1", "--wait", "0.2"]);
    let out = probe.output().expect("run");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no live pipeline"), "{err}");
}
