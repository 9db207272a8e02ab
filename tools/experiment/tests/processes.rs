//! `--clock lockstep` across the stage processes (touchplan_runtime::lockstep): the shipped
//! binaries under the supervisor, the ethercat stage as the cycle master waiting for the tactile,
//! filter and planner stages and for this experiment's recorder and goal sender after every
//! cycle. A shortened scene (the combined controller: the band taken out of the scene during
//! the run, a sim control at a virtual time) run three times: on this host as it is, beside a
//! CPU load on every core (`stress-ng`, else busy threads), and with the whole pipeline on one
//! CPU (the affinity of the spawning thread, inherited by every process). Asserted: report.md
//! identical byte for byte, every message of the cycle's path identical per topic (payload and
//! log time, in order), no sample lost, every cycle acknowledged by every stage, and the table
//! equal to the in-process lockstep run's (the binaries compute what their libraries do).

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

/// The topics every stage of the cycle's path publishes per cycle, and the goal and control
/// the experiment sends at virtual times: identical from run to run. (Not compared: the
/// supervisor's and the stages' bookkeeping on the host's clock: heartbeats, the roster, the
/// power refreshes and the relay's state, the clock's own ticks and acknowledgements.)
const PATH_TOPICS: [&str; 12] = [
    "ethercat/joint_state",
    "bus/process_data_out",
    "bus/process_data_in",
    "bus/can",
    "tactile/sample",
    "filter/contact_force",
    "planner/joint_command",
    "planner/status",
    "planner/goal",
    "planner/active_goal",
    "sim/control",
    "sim/drive_guard",
];

fn options(out: &Path, clock: Clock) -> Options {
    let root = root();
    let mut o = Options::new(root.join("config/experiments/elastic_band.toml"), out);
    o.workdir = root.clone();
    // the pipeline's binaries, built into this target directory if missing or stale
    o.touchplan = Some(touchplan_tests::bin("touchplan"));
    o.clock = clock;
    o.controllers = vec!["combined".into()];
    // past the band's removal at 6.8 s
    o.duration_s = Some(7.2);
    o.progress = true;
    o.two_contacts = false;
    o
}

fn lockstep(out: &Path) -> touchplan_experiment::Outcome {
    run(&options(out, Clock::Lockstep)).expect("a lockstep experiment across the stage processes")
}

/// A CPU load on every core: `stress-ng` if installed (stopped with its workers when
/// dropped), else a busy thread per CPU.
enum Load {
    StressNg(#[allow(dead_code)] touchplan_tests::failover::Load),
    Threads(Arc<AtomicBool>, Vec<std::thread::JoinHandle<()>>),
}

impl Load {
    fn start() -> Self {
        if let Some(l) = touchplan_tests::failover::Load::start(300) {
            eprintln!("load: stress-ng --cpu 0");
            return Load::StressNg(l);
        }
        let cpus = std::thread::available_parallelism().map_or(2, |n| n.get());
        eprintln!("load: {cpus} busy threads (no stress-ng)");
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..cpus)
            .map(|_| {
                let stop = stop.clone();
                std::thread::spawn(move || {
                    let mut x = 0u64;
                    while !stop.load(Ordering::Relaxed) {
                        x = std::hint::black_box(
                            x.wrapping_mul(6364136223846793005).wrapping_add(1),
                        );
                    }
                })
            })
            .collect();
        Load::Threads(stop, threads)
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        if let Load::Threads(stop, threads) = self {
            stop.store(true, Ordering::Relaxed);
            for t in threads.drain(..) {
                let _ = t.join();
            }
        }
    }
}

/// Runs `f` on a thread bound to CPU 0 (every process it spawns inherits the affinity).
fn on_cpu0<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    std::thread::scope(|s| {
        s.spawn(|| {
            // SAFETY: a zeroed cpu_set_t with CPU 0 set, for this thread.
            unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                libc::CPU_SET(0, &mut set);
                assert_eq!(
                    libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set),
                    0,
                    "sched_setaffinity"
                );
            }
            f()
        })
        .join()
        .expect("the run on CPU 0")
    })
}

fn inproc_md(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("in-process/report.md")).expect("the in-process report")
}

type Msgs = std::collections::BTreeMap<String, Vec<(u64, Vec<u8>)>>;

fn messages(path: &Path) -> Msgs {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut by_topic = Msgs::new();
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("a message");
        if let Some(t) = PATH_TOPICS.iter().find(|t| m.channel.topic.ends_with(*t)) {
            by_topic
                .entry(t.to_string())
                .or_default()
                .push((m.log_time, m.data.into_owned()));
        }
    }
    by_topic
}

/// The first difference per topic, in words.
fn differences(a: &Msgs, b: &Msgs) -> Vec<String> {
    let mut out = Vec::new();
    for t in PATH_TOPICS {
        let (x, y) = (
            a.get(t).map_or(&[][..], Vec::as_slice),
            b.get(t).map_or(&[][..], Vec::as_slice),
        );
        if let Some((i, (p, q))) = x.iter().zip(y).enumerate().find(|(_, (p, q))| p != q) {
            out.push(format!(
                "{t}: message {i} differs (log time {} against {}):\n  {}\n  {}",
                p.0,
                q.0,
                String::from_utf8_lossy(&p.1),
                String::from_utf8_lossy(&q.1)
            ));
        } else if x.len() != y.len() {
            out.push(format!("{t}: {} messages against {}", x.len(), y.len()));
        }
    }
    out
}

#[test]
fn lockstep_across_the_stage_processes_is_the_same_on_a_busy_host_and_on_one_cpu() {
    let dir = std::env::temp_dir().join(format!("tp-processes-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let t0 = std::time::Instant::now();
    let a = lockstep(&dir.join("a"));
    let wall_a = t0.elapsed().as_secs_f64();
    let b = {
        let _load = Load::start();
        lockstep(&dir.join("b"))
    };
    let c = on_cpu0(|| lockstep(&dir.join("c")));
    let inproc = run(&options(&dir.join("in-process"), Clock::InProcess)).expect("in process");

    // the report names its recordings: the run's own directory
    let md = |d: &str| {
        let text = std::fs::read_to_string(dir.join(d).join("report.md")).expect("report.md");
        text.replace(&dir.join(d).display().to_string(), "DIR")
    };
    let (ma, mb, mc) = (md("a"), md("b"), md("c"));
    assert!(
        ma.contains("## Clock: lockstep (the stage processes)"),
        "{ma}"
    );
    assert!(ma.contains("Every run valid."), "{ma}");
    assert_eq!(ma, mb, "the run beside a CPU load gave a different report");
    assert_eq!(ma, mc, "the run on one CPU gave a different report");
    for o in [&a, &b, &c] {
        for v in &o.validity {
            assert!(v.valid(), "{:?}", v.reasons());
        }
        for r in &o.runs {
            assert_eq!(r.summary.total_lost(), 0, "{}: samples lost", r.controller);
        }
    }
    // The table is the in-process lockstep run's (the binaries compute what their libraries
    // do; the start-up differs: the process run starts its clock when the pipeline is up, the
    // in-process one with the drives' enabling, so the goal meets a scene a few cycles older:
    // within 0.01 of each figure).
    let row = |m: &str| -> Vec<f64> {
        let line = (m.lines())
            .find(|l| l.starts_with("| combined | ") && l.matches('|').count() == 9)
            .unwrap_or_else(|| panic!("no table row in\n{m}"));
        (line.split('|').skip(2))
            .filter_map(|c| c.trim().parse::<f64>().ok())
            .collect()
    };
    let (rp, ri) = (row(&ma), row(&inproc_md(&dir)));
    assert_eq!(rp.len(), 7, "{rp:?}");
    for (i, (p, q)) in rp.iter().zip(&ri).enumerate() {
        assert!(
            (p - q).abs() <= 0.01,
            "column {i}: {p} across processes, {q} in process"
        );
    }
    eprintln!("table across processes {rp:?}, in process {ri:?}");
    drop(inproc);

    let rec = |d: &str| messages(&dir.join(d).join("combined.mcap"));
    let (ra, rb, rc) = (rec("a"), rec("b"), rec("c"));
    for t in [
        "ethercat/joint_state",
        "tactile/sample",
        "planner/goal",
        "sim/control",
    ] {
        assert!(
            ra.get(t).is_some_and(|v| !v.is_empty()),
            "no {t} message recorded"
        );
    }
    let diff: Vec<_> = differences(&ra, &rb)
        .into_iter()
        .map(|d| format!("a/b (CPU load): {d}"))
        .chain(
            differences(&ra, &rc)
                .into_iter()
                .map(|d| format!("a/c (one CPU): {d}")),
        )
        .collect();
    assert!(diff.is_empty(), "recordings differ:\n{}", diff.join("\n"));
    let n: usize = ra.values().map(Vec::len).sum();
    let simulated = a.runs[0].simulated_s.expect("lockstep");
    eprintln!(
        "lockstep across processes: {n} messages of the cycle's path identical in the three runs; \
         first run {:.1} simulated s (with the second before the goal) in {wall_a:.1} s wall",
        simulated + 1.0
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The paper's findings on the lockstep runs of the stage binaries (the full scene: the
/// findings need the whole line).
#[test]
fn the_papers_findings_hold_on_the_lockstep_runs_of_the_stage_processes() {
    let dir = std::env::temp_dir().join(format!("tp-processes-findings-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut o = options(&dir, Clock::Lockstep);
    o.controllers = vec!["baseline".into(), "gradient".into(), "feedback".into()];
    o.duration_s = None;
    let out = run(&o).expect("the lockstep experiment");
    for v in &out.validity {
        assert!(v.valid(), "{:?}", v.reasons());
    }
    let findings = touchplan_experiment::findings::check(&out.report.metrics).expect("three runs");
    for f in &findings {
        eprintln!("{} {}", if f.ok { "ok  " } else { "FAIL" }, f.what);
    }
    let failed: Vec<_> = findings.iter().filter(|f| !f.ok).collect();
    assert!(failed.is_empty(), "findings not reproduced: {failed:#?}");
    // Beyond the paper: the online stiffness estimate (planner/status) finds the band's
    // c_p = 60 N/m within 10 % from its first valid value on, within 1 s of the contact: on
    // the lockstep clock this is the estimator's alone, the same on any host.
    let base = &out.loaded[0];
    let contact = touchplan_report::Metrics::of(base, 2.0)
        .first_contact
        .expect("the baseline touches the band");
    let series = touchplan_experiment::stiffness::read(base)
        .expect("planner/status")
        .samples;
    let worst = (series.iter())
        .filter(|(t, c)| c.is_some() && *t <= contact + 1.0)
        .filter_map(|(_, c)| *c)
        .map(|c| (c - 60.0_f64).abs() / 60.0)
        .fold(f64::NAN, f64::max);
    eprintln!(
        "stiffness within 1 s of the contact: largest error {:.2} %",
        worst * 100.0
    );
    assert!(worst <= 0.10, "{:.1} % off c_p", worst * 100.0);
    let _ = std::fs::remove_dir_all(&dir);
}
