//! `--clock lockstep` (touchplan_experiment::clock): the elastic-band experiment with the
//! stages' own cycle steps on one virtual clock. Run twice on this host as it is, and once
//! beside a CPU load on every core (busy threads in this process, as many as there are CPUs):
//! report.md identical byte for byte (tables, stiffness, the per-run digests of every cycle's
//! numbers), the digests equal, and the paper's findings hold on the lockstep runs (over the
//! experiment's full duration: a shortened one ends before the feedback controller's release).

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
    o.clock = Clock::Lockstep;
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
    let _ = std::fs::remove_dir_all(&dir);
}
