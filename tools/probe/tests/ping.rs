//! `touchplan-probe ping` against its own responder in a sandbox of its own: every transport
//! completes the asked number of round trips with ordered, finite percentiles, and the ratios
//! are reported. No absolute time is asserted.

use std::process::Command;
use touchplan_runtime::testing::Sandbox;

#[test]
fn ping_runs_every_transport_and_reports_ratios() {
    let sb = Sandbox::new("probe-ping");
    let n = 300;
    let mut cmd: Command = sb.command(env!("CARGO_BIN_EXE_touchplan-probe"));
    cmd.args([
        "ping",
        "--count",
        &n.to_string(),
        "--warmup",
        "50",
        "--payload",
        "100",
        "--json",
    ]);
    let out = cmd.output().expect("run touchplan-probe ping");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "ping failed: {stderr}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&out.stdout)));
    assert_eq!(v["payload_bytes"], 100);
    assert_eq!(v["socket_message_bytes"], 124);
    assert_eq!(v["count"], n);
    let transports = v["transports"].as_array().expect("transports");
    let names: Vec<&str> = transports
        .iter()
        .map(|t| t["name"].as_str().expect("name"))
        .collect();
    assert_eq!(
        names,
        [
            "iceoryx2_event",
            "iceoryx2_epoll",
            "iceoryx2_busy",
            "uds_stream",
            "uds_dgram"
        ]
    );
    for t in transports {
        let name = t["name"].as_str().expect("name");
        if name == "iceoryx2_busy" && t.get("skipped").is_some() {
            // Only on a one-CPU machine.
            continue;
        }
        assert_eq!(t["count"], n, "{name}");
        let r = &t["rtt_us"];
        let get = |k: &str| r[k].as_f64().unwrap_or_else(|| panic!("{name}.{k}: {r}"));
        let (min, p50, p90, p99, p999, max) = (
            get("min"),
            get("p50"),
            get("p90"),
            get("p99"),
            get("p999"),
            get("max"),
        );
        for x in [min, p50, p90, p99, p999, max] {
            assert!(x.is_finite() && x > 0.0, "{name}: {r}");
        }
        assert!(
            min <= p50 && p50 <= p90 && p90 <= p99 && p99 <= p999 && p999 <= max,
            "{name}: {r}"
        );
    }
    let ratios = &v["ratios"];
    let event = ratios["event_over_uds_p50"].as_f64().expect("event ratio");
    assert!(event.is_finite() && event > 0.0);
    assert!(ratios["event_over_uds_dgram_p50"].as_f64().is_some());
    assert!(ratios["epoll_over_uds_p50"].as_f64().is_some());
    if transports[2].get("skipped").is_none() {
        assert!(ratios["busy_over_uds_p50"].as_f64().is_some());
    }
    // The responder is gone and both nodes removed their files.
    assert!(
        sb.leftovers().is_empty(),
        "files left behind: {:?}",
        sb.leftovers()
    );
}

#[test]
fn ping_refuses_a_payload_too_large() {
    let sb = Sandbox::new("probe-ping-big");
    let mut cmd = sb.command(env!("CARGO_BIN_EXE_touchplan-probe"));
    cmd.args(["ping", "--payload", "70000", "--count", "10"]);
    let out = cmd.output().expect("run");
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("larger than 65536"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
