//! `--clock lockstep` (touchplan_experiment::clock): the elastic-band experiment with the
//! stages' own cycle steps on one virtual clock. Run twice on this host as it is, and once
//! beside a CPU load on every core (busy threads in this process, as many as there are CPUs):
//! report.md identical byte for byte (tables, stiffness, the per-run digests of every cycle's
//! numbers), the digests equal, the recordings (`DIR/<controller>.mcap`) identical message for
//! message (topic, times, payload; the first differing message named), and the paper's
//! findings hold on the lockstep runs (over the experiment's full duration: a shortened one
//! ends before the feedback controller's release).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use touchplan_experiment::clock::Clock;
use touchplan_experiment::{Options, run};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("root")
}

fn lockstep(out: &Path) -> touchplan_experiment::Outcome {
    let root = root();
    let mut o = Options::new(root.join("config/experiments/elastic_band.toml"), out);
    o.workdir = root;
    o.clock = Clock::InProcess;
    o.controllers = vec!["baseline".into(), "gradient".into(), "feedback".into()];
    o.progress = true;
    o.two_contacts = false;
    run(&o).expect("lockstep experiment")
}

#[test]
fn lockstep_runs_are_identical_on_a_busy_host_and_keep_the_papers_findings() {
    let dir = std::env::temp_dir().join(format!("tp-clock-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let a = lockstep(&dir.join("a"));
    let b = lockstep(&dir.join("b"));
    // Busy: a spinning thread per CPU beside the third run.
    let stop = Arc::new(AtomicBool::new(false));
    let burners: Vec<_> = (0..std::thread::available_parallelism().map_or(2, |n| n.get()))
        .map(|_| {
            let stop = stop.clone();
            std::thread::spawn(move || {
                let mut x = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                }
            })
        })
        .collect();
    let c = lockstep(&dir.join("c"));
    stop.store(true, Ordering::Relaxed);
    for t in burners {
        let _ = t.join();
    }
    let md = |d: &str| std::fs::read_to_string(dir.join(d).join("report.md")).expect("report.md");
    let (ma, mb, mc) = (md("a"), md("b"), md("c"));
    assert!(ma.contains("## Clock: lockstep"), "{ma}");
    assert_eq!(ma, mb, "two lockstep runs gave different reports");
    assert_eq!(ma, mc, "the run beside a CPU load gave a different report");
    for (x, y) in a.lockstep.iter().zip(b.lockstep.iter().chain(&c.lockstep)) {
        assert_eq!(x.digest, y.digest, "{}", x.controller);
    }
    let wall: f64 = a.lockstep.iter().map(|r| r.wall_s).sum();
    let simulated: f64 = a.lockstep.iter().map(|r| r.simulated_s).sum();
    eprintln!(
        "lockstep: {simulated:.1} simulated s in {wall:.1} s wall ({:.1}x real time); digests {}",
        simulated / wall,
        a.lockstep
            .iter()
            .map(|r| format!("{} {}", r.controller, r.digest))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let findings =
        touchplan_experiment::findings::check(&a.report.metrics).expect("the three runs");
    let failed: Vec<_> = findings.iter().filter(|f| !f.ok).collect();
    for f in &findings {
        eprintln!("{} {}", if f.ok { "ok  " } else { "FAIL" }, f.what);
    }
    assert!(
        failed.is_empty(),
        "findings not reproduced in lockstep: {failed:#?}"
    );
    for ctl in ["baseline", "gradient", "feedback"] {
        let rec = |d: &str| dir.join(d).join(format!("{ctl}.mcap"));
        let ma = messages(&rec("a"));
        check_recording(ctl, &ma);
        same_messages(&format!("{ctl}: a/b"), &ma, &messages(&rec("b")));
        same_messages(&format!("{ctl}: a/c (CPU load)"), &ma, &messages(&rec("c")));
        eprintln!(
            "{ctl}.mcap: {} messages, identical in the three runs",
            ma.len()
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// One message: channel topic, log time, publish time, payload.
type Msg = (String, u64, u64, Vec<u8>);

fn messages(path: &Path) -> Vec<Msg> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    mcap::MessageStream::new(&bytes)
        .expect("an MCAP file")
        .map(|m| {
            let m = m.expect("a message");
            (
                m.channel.topic.clone(),
                m.log_time,
                m.publish_time,
                m.data.into_owned(),
            )
        })
        .collect()
}

/// The recorder's channels of the planner's path, every message at its virtual time.
fn check_recording(ctl: &str, msgs: &[Msg]) {
    for topic in [
        "ethercat/joint_state",
        "filter/contact_force",
        "tactile/sample",
        "planner/joint_command",
        "planner/status",
        "planner/goal",
    ] {
        let n = msgs.iter().filter(|m| m.0 == topic).count();
        assert!(n > 0, "{ctl}.mcap has no {topic} message");
    }
    for (topic, log, publish, data) in msgs
        .iter()
        .filter(|m| m.0 != "/tf" && !m.0.starts_with("/robot"))
    {
        let v: serde_json::Value = serde_json::from_slice(data).expect("JSON");
        let t = v["header"]["t_produced_ns"].as_u64().expect("a stamp");
        assert!(
            *log == t && *publish == t && t.is_multiple_of(1_000_000),
            "{ctl}: {topic} at log {log} publish {publish}, stamped {t}: not its virtual time"
        );
    }
}

fn same_messages(what: &str, a: &[Msg], b: &[Msg]) {
    if let Some((i, (x, y))) = a.iter().zip(b).enumerate().find(|(_, (x, y))| x != y) {
        panic!(
            "{what}: message {i} differs first: {} at {} ns ({} bytes) against {} at {} ns ({} bytes):\n{}\n{}",
            x.0,
            x.1,
            x.3.len(),
            y.0,
            y.1,
            y.3.len(),
            String::from_utf8_lossy(&x.3),
            String::from_utf8_lossy(&y.3)
        );
    }
    assert_eq!(a.len(), b.len(), "{what}: message counts differ");
}
