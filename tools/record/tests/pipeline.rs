//! Records a short run of the real pipeline (`touchplan up config/launch/sim.toml --duration 6`
//! in a sandbox) and reads the file back with independent readers: the `mcap` crate's reader
//! (summary section + message stream) and, where the Python `mcap` package is installed, the
//! Python reader `tests/read_mcap.py`.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};
use touchplan_record::{Channel, Recorder};
use touchplan_tests::Sandbox;

struct Counted {
    count: u64,
    first_log: u64,
    last_log: u64,
}

#[test]
fn records_the_pipeline_and_independent_readers_agree() {
    let mut sb = Sandbox::new("record");
    let out = sb.dir.join("run.mcap");
    // The recorder starts first: no service exists yet, each is picked up when it appears.
    let rec = Recorder::builder(sb.namespace.clone())
        .iox_settings(sb.settings.clone())
        .output(&out)
        .start()
        .expect("recorder start");
    let mut up = sb.command("touchplan");
    up.args(["up", "config/launch/sim.toml", "--duration", "6"]);
    sb.spawn("supervisor", up);
    let t0 = Instant::now();
    while sb.is_alive("supervisor") {
        assert!(
            t0.elapsed() < Duration::from_secs(240),
            "touchplan up --duration 6 did not end"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let summary = rec.stop().expect("recorder stop");
    println!("{summary}");

    let bytes = std::fs::read(&out).expect("read the recording");
    // The summary section (what Foxglove / PlotJuggler use to open the file).
    let s = mcap::read::Summary::read(&bytes)
        .expect("summary readable")
        .expect("the file has a summary section");
    let stats = s.stats.as_ref().expect("statistics record");
    let mut by_topic = BTreeMap::new();
    for ch in s.channels.values() {
        by_topic.insert(ch.topic.clone(), ch.clone());
    }
    for c in Channel::ALL {
        let ch = by_topic
            .get(c.topic())
            .unwrap_or_else(|| panic!("channel {} missing", c.topic()));
        let schema = ch.schema.as_ref().expect("schema");
        assert_eq!(schema.name, c.type_name());
        assert_eq!(schema.encoding, "jsonschema");
        assert_eq!(ch.message_encoding, "json");
        let js: serde_json::Value = serde_json::from_slice(&schema.data).expect("schema is JSON");
        assert_eq!(js["type"], "object");
        assert_eq!(ch.metadata["service"], sb.namespace.join(c.topic()));
    }

    // Every message, through the crate's reader (CRCs checked).
    let mut counts: BTreeMap<String, Counted> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).expect("message stream") {
        let m = m.expect("message");
        let v: serde_json::Value = serde_json::from_slice(&m.data).expect("message is JSON");
        let t = v["header"]["t_produced_ns"]
            .as_u64()
            .expect("header.t_produced_ns");
        if t != 0 {
            assert_eq!(m.log_time, t, "log_time is the sample's t_produced_ns");
        }
        assert!(m.publish_time >= m.log_time, "received before produced?");
        let e = counts.entry(m.channel.topic.clone()).or_insert(Counted {
            count: 0,
            first_log: u64::MAX,
            last_log: 0,
        });
        e.count += 1;
        e.first_log = e.first_log.min(m.log_time);
        e.last_log = e.last_log.max(m.log_time);
    }
    let total: u64 = counts.values().map(|c| c.count).sum();
    assert_eq!(total, stats.message_count);
    assert_eq!(total, summary.total_written());
    for st in &summary.channels {
        let n = counts.get(st.channel.topic()).map_or(0, |c| c.count);
        assert_eq!(n, st.written, "{}", st.channel);
        assert_eq!(st.received, st.written + st.dropped, "{}", st.channel);
    }

    // Plausible amounts: the 1 kHz channels near 1 kHz over their recorded span.
    for c in [
        Channel::JointState,
        Channel::ProcessDataOut,
        Channel::ProcessDataIn,
        Channel::ContactForce,
        Channel::PlannerStatus,
        Channel::JointCommand,
    ] {
        let k = counts
            .get(c.topic())
            .unwrap_or_else(|| panic!("no {c} messages"));
        let span = (k.last_log - k.first_log) as f64 * 1e-9;
        let rate = (k.count - 1) as f64 / span;
        println!("{c}: {} messages over {span:.2} s = {rate:.0}/s", k.count);
        assert!(k.count > 1000, "{c}: only {} messages", k.count);
        assert!((500.0..1100.0).contains(&rate), "{c}: {rate:.0}/s");
    }
    for c in [
        Channel::Tactile,
        Channel::Heartbeat,
        Channel::CanBus,
        Channel::PowerCommand,
        Channel::RelayState,
    ] {
        assert!(
            counts.get(c.topic()).is_some_and(|k| k.count > 10),
            "{c}: too few messages"
        );
    }
    let st = summary.channel(Channel::JointState).expect("joint_state");
    assert!(st.opened && st.publishers >= 1);

    python_reader(&out, &counts);
}

/// The Python `mcap` package as a third, independent reader, where it is installed.
fn python_reader(path: &Path, counts: &BTreeMap<String, Counted>) {
    let has = Command::new("python3")
        .args(["-c", "import mcap"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has {
        println!("NOTICE: python3 module `mcap` not available: Python reader check skipped");
        return;
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_mcap.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(path)
        .output()
        .expect("run read_mcap.py");
    assert!(
        out.status.success(),
        "read_mcap.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("read_mcap.py output");
    for c in Channel::ALL {
        let t = &v["topics"][c.topic()];
        assert_eq!(t["schema"], c.type_name(), "python: {c}");
        assert_eq!(t["schema_encoding"], "jsonschema");
        assert_eq!(t["message_encoding"], "json");
        let n = counts.get(c.topic()).map_or(0, |k| k.count);
        assert_eq!(t["count"].as_u64(), Some(n), "python count of {c}");
    }
    println!("python mcap reader agrees on every channel");
}
