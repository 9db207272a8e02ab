//! The elastic-band experiment end to end: `touchplan-experiment elastic-band` for all three
//! controllers into a temporary directory (run once, shared by both tests), then
//!
//! - the plumbing: three recordings, the figures, report.md with one row per controller, the
//!   launch files;
//! - the paper's findings (Sec. V, Fig. 6 and 7) as assertions over the recorded runs.
//!
//! The scene is the physics set-up under `config/experiments/elastic_band/` when all of its files
//! exist; until then a scratch copy of the default sim and planner configurations (only the
//! controller changed, the start configuration of `config/robot/README.md`) and the README's
//! suggested line.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;
use touchplan_report::{Metrics, load_run};

const CONTROLLERS: [&str; 3] = ["baseline", "gradient", "feedback"];
const SCENE_FILES: [&str; 5] = [
    "sim.toml",
    "goal.toml",
    "baseline.toml",
    "gradient.toml",
    "feedback.toml",
];

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("repo root")
}

struct Shared {
    out: PathBuf,
    stdout: String,
    scratch: bool,
    metrics: Vec<Metrics>,
    seconds: f64,
}

/// The scratch scene in `dir`; returns the experiment file.
fn scratch_experiment(root: &Path, dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir).expect("scratch dir");
    let sim = std::fs::read_to_string(root.join("config/sim/default.toml")).expect("sim default");
    let q0 = "initial_q = [0.62, -0.27, -0.72, 0.82, 0.0, 0.51, 0.0, 0.37, 0.0]";
    let sim: String = sim
        .lines()
        .map(|l| if l.starts_with("initial_q") { q0 } else { l })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(dir.join("sim.toml"), sim).expect("sim");
    let planner =
        std::fs::read_to_string(root.join("config/planner/default.toml")).expect("planner");
    for (name, kind) in [
        ("baseline", "baseline"),
        ("gradient", "gradient"),
        ("feedback", "nullspace"),
    ] {
        let text = planner.replace(
            "controller = \"nullspace\"",
            &format!("controller = \"{kind}\""),
        );
        std::fs::write(dir.join(format!("{name}.toml")), text).expect("planner copy");
    }
    std::fs::write(
        dir.join("goal.toml"),
        "waypoints = [[1.4496, 0.1267, 0.8948]]\ndurations = [5.0]\nstart_after_s = 1.0\n",
    )
    .expect("goal");
    let exp = std::fs::read_to_string(root.join("config/experiments/elastic_band.toml"))
        .expect("experiment file")
        .replace(
            "config/experiments/elastic_band/",
            &format!("{}/", dir.display()),
        );
    let path = dir.join("elastic_band.toml");
    std::fs::write(&path, exp).expect("experiment");
    path
}

fn experiment() -> &'static Shared {
    static SHARED: OnceLock<Shared> = OnceLock::new();
    SHARED.get_or_init(|| {
        let root = repo_root();
        // The pipeline's binaries, built into this target directory if missing or stale.
        let _ = touchplan_tests::bin("touchplan");
        let out = std::env::temp_dir().join(format!("tp-experiment-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let scene = root.join("config/experiments/elastic_band");
        let scratch = !SCENE_FILES.iter().all(|f| scene.join(f).is_file());
        let exp = if scratch {
            println!(
                "NOTICE: config/experiments/elastic_band/ is not complete: scratch scene (default sim and planner configs, README line)"
            );
            scratch_experiment(&root, &out.join("scratch"))
        } else {
            root.join("config/experiments/elastic_band.toml")
        };
        let t0 = Instant::now();
        let o = Command::new(env!("CARGO_BIN_EXE_touchplan-experiment"))
            .current_dir(&root)
            .env("TOUCHPLAN_LOG", "warn")
            .args(["elastic-band", "--out"])
            .arg(&out)
            .arg("--experiment")
            .arg(&exp)
            .args(["--controllers", "baseline,gradient,feedback"])
            .output()
            .expect("run touchplan-experiment");
        let seconds = t0.elapsed().as_secs_f64();
        let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
        eprintln!("{}", String::from_utf8_lossy(&o.stderr));
        assert!(o.status.success(), "touchplan-experiment failed: {:?}", o.status);
        println!("{stdout}");
        println!("experiment took {seconds:.1} s");
        let cfg = touchplan_experiment::ExperimentConfig::load(&exp).expect("experiment file");
        let metrics = CONTROLLERS
            .iter()
            .map(|c| {
                let run = load_run(out.join(format!("{c}.mcap")), c).expect("recording");
                Metrics::of(&run, cfg.threshold_n)
            })
            .collect();
        Shared {
            out,
            stdout,
            scratch,
            metrics,
            seconds,
        }
    })
}

/// The last of the two tests to pass removes the output (a failure leaves it for inspection).
fn passed(s: &Shared) {
    static PASSED: AtomicUsize = AtomicUsize::new(0);
    if PASSED.fetch_add(1, Ordering::SeqCst) + 1 == 2 {
        let _ = std::fs::remove_dir_all(&s.out);
    }
}

#[test]
fn three_recordings_figures_and_a_report_with_a_row_per_controller() {
    let s = experiment();
    for c in CONTROLLERS {
        let mcap = s.out.join(format!("{c}.mcap"));
        assert!(
            std::fs::metadata(&mcap).is_ok_and(|m| m.len() > 10_000),
            "{}",
            mcap.display()
        );
        let launch = std::fs::read_to_string(s.out.join(c).join("launch.toml")).expect("launch");
        assert!(launch.contains(&format!("{c}.toml")), "{launch}");
    }
    for f in ["fig6.png", "fig7.png", "fig6.svg", "fig7.svg"] {
        assert!(
            std::fs::metadata(s.out.join(f)).is_ok_and(|m| m.len() > 5_000),
            "{f}"
        );
    }
    let md = std::fs::read_to_string(s.out.join("report.md")).expect("report.md");
    for (text, what) in [(md.as_str(), "report.md"), (s.stdout.as_str(), "stdout")] {
        let rows: Vec<&str> = text
            .lines()
            .filter(|l| {
                CONTROLLERS
                    .iter()
                    .any(|c| l.starts_with(&format!("| {c} |")))
            })
            .collect();
        assert_eq!(rows.len(), 3, "{what}:\n{text}");
    }
    // Every run recorded the channels the figures need.
    for m in &s.metrics {
        assert!(m.peak_force.is_finite() && m.peak_q_dot_sq > 0.0, "{m:?}");
    }
    passed(s);
}

/// Sec. V of the paper: the baseline pushes into the band; both tactile controllers keep the
/// force low; the feedback controller reduces it faster than the gradient approach, with higher
/// joint velocities; neither removes the contact; both keep the end effector on its line.
#[test]
fn the_papers_findings_hold() {
    let s = experiment();
    let by = |name: &str| {
        s.metrics
            .iter()
            .find(|m| m.label == name)
            .expect("controller")
    };
    let (base, grad, fb) = (by("baseline"), by("gradient"), by("feedback"));
    let mut failed = Vec::new();
    let mut check = |ok: bool, what: String| {
        println!("{} {what}", if ok { "ok  " } else { "FAIL" });
        if !ok {
            failed.push(what);
        }
    };
    check(
        base.peak_force > 20.0,
        format!("baseline peak force {:.2} N > 20 N", base.peak_force),
    );
    for m in [grad, fb] {
        check(
            m.peak_force < 15.0,
            format!("{} peak force {:.2} N < 15 N", m.label, m.peak_force),
        );
        check(
            m.force_end > 0.5,
            format!(
                "{} force at the end {:.2} N > 0.5 N (contact not removed)",
                m.label, m.force_end
            ),
        );
        check(
            m.max_deviation < 0.005,
            format!(
                "{} end-effector deviation {:.4} m < 0.005 m",
                m.label, m.max_deviation
            ),
        );
    }
    let sooner = match (fb.release_time, grad.release_time) {
        (Some(f), Some(g)) => f < g,
        (Some(_), None) => true,
        _ => false,
    };
    check(
        sooner,
        format!(
            "feedback below 10 N sooner after contact ({:?} s) than gradient ({:?} s)",
            fb.release_time, grad.release_time
        ),
    );
    check(
        fb.peak_q_dot_sq > grad.peak_q_dot_sq,
        format!(
            "feedback peak q_dot^T q_dot {:.4} > gradient's {:.4} (peak joint speed {:.3} vs {:.3} rad/s)",
            fb.peak_q_dot_sq, grad.peak_q_dot_sq, fb.peak_joint_speed, grad.peak_joint_speed
        ),
    );
    println!(
        "scene: {}; experiment {:.1} s",
        if s.scratch {
            "scratch (defaults)"
        } else {
            "config/experiments/elastic_band/"
        },
        s.seconds
    );
    assert!(
        failed.is_empty(),
        "findings not reproduced (output kept in {}):\n{}",
        s.out.display(),
        failed.join("\n")
    );
    passed(s);
}
