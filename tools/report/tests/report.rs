//! load_run on a synthetic recording in touchplan-record's format with known answers, the
//! report's files (PNG, SVG, report.md) produced and non-trivial, and no report of an empty
//! recording.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use touchplan_ipc::registry::{self, RawSample, TopicInfo};
use touchplan_ipc::topics;
use touchplan_ipc::{JointState, PlannerStatus, TactileSample, TaskGoal};
use touchplan_report::{Metrics, load_run, write_report};

const T0: u64 = 1_000_000_000_000;

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tp-report-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("tmp dir");
    d
}

fn sample<T: touchplan_ipc::Contract>(t: &'static TopicInfo, v: &T) -> RawSample {
    RawSample::new(t, v).expect("the topic's type")
}

/// A 5 s run: goal at T0; force 0 until 1 s, rising to `peak` at 2 s, then down to `end` at
/// 3 s; joint 2 moving at 0.5 rad/s from 1 to 2 s; the end effector 2 mm off the line at 2 s.
fn synthetic(path: &Path, peak: f64, end: f64) {
    let file = std::fs::File::create(path).expect("create");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(file)).expect("writer");
    let mut ids = BTreeMap::new();
    let tactile = registry::info(&topics::TACTILE).expect("tactile");
    let joint_state = registry::info(&topics::JOINT_STATE).expect("joint state");
    let status = registry::info(&topics::PLANNER_STATUS).expect("status");
    let goal = registry::info(&topics::TASK_GOAL).expect("goal");
    for c in [tactile, joint_state, status, goal] {
        let s = serde_json::to_vec(&c.schema()).expect("schema");
        let sid = w.add_schema(c.type_name, "jsonschema", &s).expect("schema");
        let cid = w
            .add_channel(sid, c.suffix, "json", &BTreeMap::new())
            .expect("channel");
        ids.insert(c.key, cid);
    }
    let mut put = |p: RawSample, seq: u32| {
        let t = p.header().t_produced_ns;
        let data = serde_json::to_vec(&p.to_json()).expect("json");
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ids[p.topic().key],
                sequence: seq,
                log_time: t,
                publish_time: t,
            },
            &data,
        )
        .expect("write");
    };
    let mut g = TaskGoal {
        count: 1,
        ..Default::default()
    };
    g.waypoints[0] = [1.0, 0.0, 1.0];
    g.durations[0] = 4.0;
    g.header.t_produced_ns = T0;
    put(sample(goal, &g), 0);
    for i in 0..=5000u32 {
        let t = f64::from(i) * 1e-3;
        let ns = T0 + u64::from(i) * 1_000_000;
        let f = if t < 1.0 {
            0.0
        } else if t < 2.0 {
            peak * (t - 1.0)
        } else if t < 3.0 {
            peak + (end - peak) * (t - 2.0)
        } else {
            end
        };
        if i % 4 == 0 {
            let mut s = TactileSample::default();
            s.header.t_produced_ns = ns;
            s.force = [0.6 * f, 0.8 * f, 0.0]; // |F| = f
            put(sample(tactile, &s), i / 4);
        }
        let mut js = JointState {
            count: 9,
            ..Default::default()
        };
        js.header.t_produced_ns = ns;
        if (1.0..2.0).contains(&t) {
            js.velocity[1] = 0.5;
            js.velocity[2] = -0.2;
        }
        put(sample(joint_state, &js), i);
        let mut st = PlannerStatus::default();
        st.header.t_produced_ns = ns;
        let s = t / 4.0;
        let bulge = 0.002 * (-(t - 2.0).powi(2) * 20.0).exp();
        st.w = [s.min(1.0), bulge, 1.0];
        st.w_d = [s.min(1.0), 0.0, 1.0];
        put(sample(status, &st), i);
    }
    w.finish().expect("finish");
}

#[test]
fn a_synthetic_recording_gives_the_known_metrics() {
    let dir = tmp("metrics");
    let p = dir.join("a.mcap");
    synthetic(&p, 20.0, 4.0);
    let run = load_run(&p, "a").expect("load");
    assert_eq!(run.t0_ns, T0);
    assert_eq!(run.force.len(), 1251);
    let m = Metrics::of(&run, 2.0);
    assert!((m.peak_force - 20.0).abs() < 1e-6, "{}", m.peak_force);
    assert!((m.force_end - 4.0).abs() < 1e-6);
    // Above 2 N from 1.1 s to the end (5 s), 4 ms samples.
    assert!((m.time_above - 3.9).abs() < 0.01, "{}", m.time_above);
    // 10 N on the way down at 2.625 s: 1.525 s after the contact at 1.1 s.
    let r = m.release_time.expect("released");
    assert!((r - 1.525).abs() < 0.01, "{r}");
    // Line from w_d at the goal, (0, 0, 1), to the way-point (1, 0, 1); 2 mm bulge.
    assert!(
        (m.max_deviation - 0.002).abs() < 1e-5,
        "{}",
        m.max_deviation
    );
    assert!((m.peak_joint_speed - 0.5).abs() < 1e-12);
    assert!((m.peak_q_dot_sq - 0.29).abs() < 1e-9);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_report_writes_non_trivial_figures_and_a_table() {
    let dir = tmp("files");
    let a = dir.join("baseline.mcap");
    let b = dir.join("feedback.mcap");
    synthetic(&a, 25.0, 20.0);
    synthetic(&b, 12.0, 3.0);
    let runs = vec![
        load_run(&a, "baseline").expect("a"),
        load_run(&b, "feedback").expect("b"),
    ];
    let out = dir.join("report");
    let rep = write_report(&runs, &out).expect("report");
    // Fig. 7: one panel per run, each naming its run and its peak (0.29 both).
    let fig7 = std::fs::read_to_string(out.join("fig7.svg")).expect("fig7.svg");
    assert!(
        fig7.contains("baseline (peak 0.290)") && fig7.contains("feedback (peak 0.290)"),
        "fig7 panels"
    );
    for f in ["fig6.png", "fig7.png"] {
        let bytes = std::fs::read(out.join(f)).expect(f);
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{f} is a PNG");
        assert!(bytes.len() > 20_000, "{f}: {} bytes", bytes.len());
    }
    for f in ["fig6.svg", "fig7.svg"] {
        let s = std::fs::read_to_string(out.join(f)).expect(f);
        assert!(s.contains("<svg") && s.contains("baseline") && s.contains("feedback"));
        assert!(
            s.contains("<polyline") || s.contains("<path"),
            "{f} has curves"
        );
        assert!(s.len() > 10_000, "{f}: {} bytes", s.len());
    }
    let md = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    let rows: Vec<&str> = md
        .lines()
        .filter(|l| l.starts_with("| baseline") || l.starts_with("| feedback"))
        .collect();
    assert_eq!(rows.len(), 2, "{md}");
    assert!(rows[0].contains("| 25.00 |"), "{}", rows[0]);
    // The baseline stays above 10 N: "-".
    assert!(rows[0].split('|').nth(5).is_some_and(|c| c.trim() == "-"));
    assert!(md.contains("fig6.png") && md.contains("tactile/sample"));
    assert_eq!(rep.metrics.len(), 2);
    assert!(rep.table.contains("peak force (N)"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn unreadable_files_are_errors_naming_the_file() {
    let dir = tmp("bad");
    let p = dir.join("not.mcap");
    std::fs::write(&p, b"hello").expect("write");
    let e = load_run(&p, "x").expect_err("an error").to_string();
    assert!(e.contains("not.mcap"), "{e}");
    let e = load_run(dir.join("missing.mcap"), "x")
        .expect_err("an error")
        .to_string();
    assert!(e.contains("missing.mcap"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A recording as touchplan-record leaves it for a namespace without data: every channel, no
/// message; with `joint_states`, 100 joint states (and still no tactile sample).
fn empty_recording(path: &Path, joint_states: bool) {
    let file = std::fs::File::create(path).expect("create");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(file)).expect("writer");
    let mut js_id = 0;
    let joint_state = registry::info(&topics::JOINT_STATE).expect("joint state");
    for c in registry::TOPICS {
        let s = serde_json::to_vec(&c.schema()).expect("schema");
        let sid = w.add_schema(c.type_name, "jsonschema", &s).expect("schema");
        let cid = w
            .add_channel(sid, c.suffix, "json", &BTreeMap::new())
            .expect("channel");
        if std::ptr::eq(c, joint_state) {
            js_id = cid;
        }
    }
    if joint_states {
        for i in 0..100u32 {
            let mut js = JointState {
                count: 9,
                ..Default::default()
            };
            js.header.t_produced_ns = T0 + u64::from(i) * 1_000_000;
            let data = serde_json::to_vec(&sample(joint_state, &js).to_json()).expect("json");
            let t = js.header.t_produced_ns;
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: js_id,
                    sequence: i,
                    log_time: t,
                    publish_time: t,
                },
                &data,
            )
            .expect("write");
        }
    }
    w.finish().expect("finish");
}

#[test]
fn an_empty_recording_is_an_error_naming_the_run_and_what_it_lacks() {
    let dir = tmp("empty");
    let (good, empty, no_force) = (
        dir.join("baseline.mcap"),
        dir.join("feedback.mcap"),
        dir.join("gradient.mcap"),
    );
    synthetic(&good, 25.0, 20.0);
    empty_recording(&empty, false);
    empty_recording(&no_force, true);
    let runs = vec![
        load_run(&good, "baseline").expect("a"),
        load_run(&empty, "feedback").expect("an empty file loads"),
        load_run(&no_force, "gradient").expect("c"),
    ];
    assert!(runs[0].missing().is_empty());
    assert_eq!(runs[1].missing().len(), 2, "{:?}", runs[1].missing());
    assert_eq!(runs[2].missing().len(), 1, "{:?}", runs[2].missing());
    let out = dir.join("report");
    let e = write_report(&runs, &out).expect_err("no report of nothing");
    let msg = e.to_string();
    assert!(
        msg.contains("feedback") && msg.contains("feedback.mcap") && msg.contains("gradient"),
        "{msg}"
    );
    assert!(
        !msg.contains("baseline"),
        "the good run is not blamed: {msg}"
    );
    assert!(
        msg.contains("tactile/sample") && msg.contains("ethercat/joint_state"),
        "{msg}"
    );
    assert_eq!(msg.matches("ethercat/joint_state").count(), 1, "{msg}");
    // Nothing was drawn: no figure of zeros that looks like a result.
    assert!(!out.join("fig6.png").exists() && !out.join("report.md").exists());

    // The command: exit 1, the same message, no panic.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_touchplan-report"))
        .arg("--out")
        .arg(&out)
        .arg(format!("feedback={}", empty.display()))
        .output()
        .expect("run touchplan-report");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("feedback")
            && err.contains("tactile/sample")
            && err.contains("ethercat/joint_state")
            && !err.contains("panicked"),
        "{err}"
    );
    eprintln!("touchplan-report on an empty recording: {err}");
    let _ = std::fs::remove_dir_all(&dir);
}
