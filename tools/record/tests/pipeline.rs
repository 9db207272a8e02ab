//! Records a short run of the real pipeline (`touchplan up config/launch/sim.toml --duration 6`
//! in a sandbox) and reads the file back with independent readers: the `mcap` crate's reader
//! (summary section + message stream) and, where a python3 with the PyPI `mcap` package is
//! available (`TOUCHPLAN_PYTHON`, else `python3`), the Python reader `tests/read_mcap.py`:
//! wall-clock log times, the URDF attachment, joint names, enum names.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use touchplan_ipc::registry::{self, TOPICS, TopicInfo};
use touchplan_ipc::topics;
use touchplan_record::Recorder;
use touchplan_tests::{Sandbox, repo_root};

fn wall_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

fn info<T: touchplan_ipc::Contract>(t: &touchplan_ipc::Topic<T>) -> &'static TopicInfo {
    registry::info(t).expect("registered")
}

struct Counted {
    count: u64,
    first_log: u64,
    last_log: u64,
}

#[test]
fn records_the_pipeline_and_independent_readers_agree() {
    let mut sb = Sandbox::new("record");
    let out = sb.dir.join("run.mcap");
    let root = repo_root();
    let t_start = wall_ns();
    // The recorder starts first: no service exists yet, each is picked up when it appears.
    let rec = Recorder::builder(sb.namespace.clone())
        .iox_settings(sb.settings.clone())
        .output(&out)
        .urdf(root.join("config/robot/crops9.urdf"))
        .launch(root.join("config/launch/sim.toml"))
        .run_dir(&root)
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
    let t_stop = wall_ns();
    println!("{summary}");
    assert!(summary.start_wall_ns.abs_diff(t_start) < 1_000_000_000);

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
    for c in TOPICS {
        let ch = by_topic
            .get(c.suffix)
            .unwrap_or_else(|| panic!("channel {} missing", c.suffix));
        let schema = ch.schema.as_ref().expect("schema");
        assert_eq!(schema.name, c.type_name);
        assert_eq!(schema.encoding, "jsonschema");
        assert_eq!(ch.message_encoding, "json");
        let js: serde_json::Value = serde_json::from_slice(&schema.data).expect("schema is JSON");
        assert_eq!(js["type"], "object");
        assert_eq!(ch.metadata["service"], sb.namespace.join(c.suffix));
    }
    let tf = by_topic.get("/tf").expect("frame transforms channel");
    assert_eq!(
        tf.schema.as_ref().map(|s| s.name.as_str()),
        Some("foxglove.FrameTransforms")
    );
    assert!(by_topic[topics::JOINT_STATE.suffix].metadata["joint_names"].contains("\""));

    // Every message, through the crate's reader (CRCs checked).
    let mut counts: BTreeMap<String, Counted> = BTreeMap::new();
    let offset: i128 = s_metadata(&bytes, "clock_offset_ns")
        .parse()
        .expect("offset");
    let mut transforms = 0u64;
    let mut urdf = 0u64;
    for m in mcap::MessageStream::new(&bytes).expect("message stream") {
        let m = m.expect("message");
        let v: serde_json::Value = serde_json::from_slice(&m.data).expect("message is JSON");
        // Wall-clock log times within the recording (a second of slack either side).
        assert!(
            m.log_time + 1_000_000_000 >= t_start && m.log_time <= t_stop + 1_000_000_000,
            "{}: log time {} outside {t_start}..{t_stop}",
            m.channel.topic,
            m.log_time
        );
        assert!(m.publish_time >= m.log_time, "received before produced?");
        if m.channel.topic == "/robot_description" {
            urdf += 1;
            assert!(
                v["data"].as_str().is_some_and(|d| d.contains("<robot")),
                "URDF"
            );
            continue;
        }
        if m.channel.topic == "/tf" {
            transforms += 1;
            let tr = &v["transforms"];
            assert!(tr.as_array().is_some_and(|a| a.len() >= 9), "{v}");
            assert_eq!(tr[0]["parent_frame_id"], "base_link");
            continue;
        }
        let t = v["header"]["t_produced_ns"]
            .as_u64()
            .expect("header.t_produced_ns");
        if t != 0 {
            // The payload keeps the monotonic stamp; the log time is its wall clock.
            assert_eq!(i128::from(m.log_time), i128::from(t) + offset, "log_time");
        }
        assert!(
            v.get("pad").is_none(),
            "{}: padding exported",
            m.channel.topic
        );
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
    assert_eq!(total + transforms + urdf, stats.message_count);
    assert_eq!((urdf, summary.urdf), (1, 1), "the URDF once");
    assert_eq!(total, summary.total_written());
    assert_eq!(transforms, summary.transforms);
    assert!(transforms > 100, "only {transforms} frame transforms");
    for st in &summary.channels {
        let n = counts.get(st.topic.suffix).map_or(0, |c| c.count);
        assert_eq!(n, st.written, "{}", st.topic.key);
        assert_eq!(st.received, st.written + st.dropped, "{}", st.topic.key);
    }

    // Plausible amounts: the 1 kHz channels near 1 kHz over their recorded span.
    for c in [
        info(&topics::JOINT_STATE),
        info(&topics::PROCESS_DATA_OUT),
        info(&topics::PROCESS_DATA_IN),
        info(&topics::CONTACT_FORCE),
        info(&topics::PLANNER_STATUS),
        info(&topics::JOINT_COMMAND),
    ] {
        let c = c.key;
        let k = counts
            .get(registry::find(c).expect("topic").suffix)
            .unwrap_or_else(|| panic!("no {c} messages"));
        let span = (k.last_log - k.first_log) as f64 * 1e-9;
        let rate = (k.count - 1) as f64 / span;
        println!("{c}: {} messages over {span:.2} s = {rate:.0}/s", k.count);
        assert!(k.count > 1000, "{c}: only {} messages", k.count);
        assert!((500.0..1100.0).contains(&rate), "{c}: {rate:.0}/s");
    }
    for c in [
        info(&topics::TACTILE),
        info(&topics::HEARTBEAT),
        info(&topics::CAN_BUS),
        info(&topics::POWER_COMMAND),
        info(&topics::RELAY_STATE),
    ] {
        assert!(
            counts.get(c.suffix).is_some_and(|k| k.count > 10),
            "{}: too few messages",
            c.key
        );
    }
    let st = summary
        .channel(info(&topics::JOINT_STATE))
        .expect("joint_state");
    assert!(st.opened && st.publishers >= 1);

    python_reader(&out, &counts, t_start, t_stop);
}

/// A value of the `touchplan` metadata record.
fn s_metadata(bytes: &[u8], key: &str) -> String {
    let s = mcap::read::Summary::read(bytes)
        .expect("summary")
        .expect("summary section");
    for idx in &s.metadata_indexes {
        let m = mcap::read::metadata(bytes, idx).expect("metadata");
        if m.name == "touchplan" {
            return m.metadata.get(key).cloned().unwrap_or_default();
        }
    }
    panic!("no touchplan metadata record")
}

/// The python3 to use: `TOUCHPLAN_PYTHON`, else `python3`.
fn python() -> String {
    std::env::var("TOUCHPLAN_PYTHON").unwrap_or_else(|_| "python3".to_string())
}

/// The Python `mcap` package as a third, independent reader, where it is installed: every
/// channel and count, wall-clock log times, the URDF attachment, joint names, enum names.
fn python_reader(path: &Path, counts: &BTreeMap<String, Counted>, t_start: u64, t_stop: u64) {
    let py = python();
    let has = Command::new(&py)
        .args(["-c", "import mcap"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has {
        println!(
            "NOTICE: {py} has no module `mcap` (pip install mcap; or set TOUCHPLAN_PYTHON): \
             the Python reader check is skipped"
        );
        return;
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_mcap.py");
    let out = Command::new(&py)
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
    for c in TOPICS {
        let t = &v["topics"][c.suffix];
        assert_eq!(t["schema"], c.type_name, "python: {}", c.key);
        assert_eq!(t["schema_encoding"], "jsonschema");
        assert_eq!(t["message_encoding"], "json");
        let n = counts.get(c.suffix).map_or(0, |k| k.count);
        assert_eq!(t["count"].as_u64(), Some(n), "python count of {}", c.key);
    }
    // Wall-clock log times: the recording's start time is the wall clock, and every log time
    // lies within a second of the recording.
    let meta = &v["metadata"]["touchplan"];
    let start: u64 = meta["start_time_ns"]
        .as_str()
        .and_then(|s| s.parse().ok())
        .expect("start_time_ns");
    assert!(
        start.abs_diff(t_start) < 1_000_000_000,
        "start {start} vs {t_start}"
    );
    for (topic, t) in v["topics"].as_object().expect("topics") {
        for k in ["first_log_time", "last_log_time"] {
            if let Some(lt) = t[k].as_u64() {
                assert!(
                    lt + 1_000_000_000 >= start && lt <= t_stop + 1_000_000_000,
                    "python: {topic} {k} {lt} not within a second of the recording ({start}..{t_stop})"
                );
            }
        }
    }
    // The URDF is attached, the joint names are there.
    let attachments = v["attachments"].as_array().expect("attachments");
    assert!(
        attachments.iter().any(|a| a["name"]
            .as_str()
            .is_some_and(|n| n.ends_with("crops9.urdf"))
            && a["size"].as_u64().is_some_and(|s| s > 1000)),
        "python: no URDF attachment in {attachments:?}"
    );
    assert!(
        attachments
            .iter()
            .any(|a| a["name"].as_str().is_some_and(|n| n.ends_with("sim.toml"))),
        "python: no launch file attachment"
    );
    let names: Vec<String> =
        serde_json::from_str(meta["joint_names"].as_str().expect("joint_names")).expect("list");
    assert_eq!(names.len(), 9, "python: joint names {names:?}");
    assert!(meta["commit"].as_str().is_some_and(|c| !c.is_empty()));
    // Enumerations and flags as names.
    let hb = &v["topics"][topics::HEARTBEAT.suffix]["first"];
    assert!(hb["state"].is_string(), "python: heartbeat state {hb}");
    let js = &v["topics"][topics::JOINT_STATE.suffix]["first"];
    assert!(js["flags"].is_array(), "python: joint state flags {js}");
    let ps = &v["topics"][topics::PLANNER_STATUS.suffix]["first"];
    assert!(
        ps["controller"].is_string() && ps["goal_state"].is_string(),
        "{ps}"
    );
    println!(
        "python mcap reader agrees: every channel, wall-clock times, URDF, joint and enum names"
    );
}
