//! The elastic-band experiment end to end: `touchplan-experiment elastic-band` for all four
//! controllers into a temporary directory (run once, shared by the tests), then
//!
//! - the plumbing: four recordings, the figures, report.md with one row per controller, the
//!   launch files;
//! - the paper's findings (Sec. V, Fig. 6 and 7) as assertions over the recorded runs of the
//!   paper's three controllers;
//! - beyond the paper, over the same recordings: the combined controller (its force at the end
//!   of the line below the feedback controller's, never above its bound, the path deviation
//!   within its bound and back on the line after the band is taken out), and the online
//!   stiffness estimate in the planner's status (c_p = 60 N/m within 10 % within 1 s of contact,
//!   invalid before).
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
use touchplan_report::relax::PathMetrics;
use touchplan_report::{Metrics, Run, load_run};

const CONTROLLERS: [&str; 4] = ["baseline", "gradient", "feedback", "combined"];
/// The tests sharing the one run (the last to pass removes the output).
const TESTS: usize = 4;
const SCENE_FILES: [&str; 6] = [
    "sim.toml",
    "goal.toml",
    "baseline.toml",
    "gradient.toml",
    "feedback.toml",
    "combined.toml",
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
    runs: Vec<Run>,
    threshold: f64,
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
        ("combined", "combined"),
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
            .args(["--controllers", "baseline,gradient,feedback,combined"])
            // This test runs beside others: validity is checked below, not made the exit.
            .arg("--allow-invalid")
            .output()
            .expect("run touchplan-experiment");
        let seconds = t0.elapsed().as_secs_f64();
        let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
        eprintln!("{}", String::from_utf8_lossy(&o.stderr));
        assert!(o.status.success(), "touchplan-experiment failed: {:?}", o.status);
        println!("{stdout}");
        // Every run says whether it was valid, in report.md and on stderr, the same way.
        let report = std::fs::read_to_string(out.join("report.md")).expect("report.md");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(report.contains("## Run validity (real time)"), "{report}");
        let invalid = report.contains("**Not valid:");
        assert_eq!(invalid, stderr.contains("NOT VALID"), "{stderr}");
        assert_eq!(!invalid, stderr.contains("every run valid"), "{stderr}");
        println!("experiment took {seconds:.1} s");
        let cfg = touchplan_experiment::ExperimentConfig::load(&exp).expect("experiment file");
        let runs: Vec<Run> = CONTROLLERS
            .iter()
            .map(|c| load_run(out.join(format!("{c}.mcap")), c).expect("recording"))
            .collect();
        let metrics = runs
            .iter()
            .map(|run| Metrics::of(run, cfg.threshold_n))
            .collect();
        Shared {
            out,
            stdout,
            scratch,
            metrics,
            runs,
            threshold: cfg.threshold_n,
            seconds,
        }
    })
}

/// The last of the two tests to pass removes the output (a failure leaves it for inspection).
fn passed(s: &Shared) {
    static PASSED: AtomicUsize = AtomicUsize::new(0);
    if PASSED.fetch_add(1, Ordering::SeqCst) + 1 == TESTS {
        let _ = std::fs::remove_dir_all(&s.out);
    }
}

#[test]
fn four_recordings_figures_and_a_report_with_a_row_per_controller() {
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
    for f in [
        "fig6.png",
        "fig7.png",
        "fig6.svg",
        "fig7.svg",
        "fig_two_contacts.png",
        "fig_two_contacts.svg",
    ] {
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
                // the metrics table's rows: a number in the second column (the validity
                // table's rows name their controller too)
                CONTROLLERS
                    .iter()
                    .any(|c| l.starts_with(&format!("| {c} |")))
                    && l.split('|')
                        .nth(2)
                        .is_some_and(|v| v.trim().parse::<f64>().is_ok())
            })
            .collect();
        assert_eq!(rows.len(), CONTROLLERS.len(), "{what}:\n{text}");
    }
    assert!(
        md.contains("two contacts at once") && md.contains("| peak force link 6 (N) |"),
        "the two-contact section:\n{md}"
    );
    assert!(
        md.contains("the online stiffness estimate")
            && md.contains("| estimate 1 s after the first contact (N/m) |"),
        "the stiffness section:\n{md}"
    );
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
    let mut failed = Vec::new();
    for f in touchplan_experiment::findings::check(&s.metrics).expect("the paper's three runs") {
        println!("{} {}", if f.ok { "ok  " } else { "FAIL" }, f.what);
        if !f.ok {
            failed.push(f.what);
        }
    }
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

/// Beyond the paper: the online stiffness estimate (RLS, planner/status `stiffness`) in the
/// baseline's recording finds the band's c_p = 60 N/m (config/scenes/elastic_band.toml) within
/// 10 % within 1 s of the first contact, and is flagged invalid before it.
#[test]
fn the_stiffness_estimate_in_the_recording_finds_c_p() {
    let s = experiment();
    if s.scratch {
        println!("scratch scene: its band is not the experiment's; skipped");
        passed(s);
        return;
    }
    let c_p = 60.0;
    let base = &s.runs[0];
    let contact = Metrics::of(base, s.threshold)
        .first_contact
        .expect("the baseline touches the band");
    let series = touchplan_experiment::stiffness::read(base)
        .expect("planner/status in the recording")
        .samples;
    let first_valid = series
        .iter()
        .find(|(_, c)| c.is_some())
        .map(|(t, _)| *t)
        .expect("a valid estimate");
    let early: Vec<f64> = series
        .iter()
        .filter(|(t, _)| *t <= contact + 1.0)
        .filter_map(|(_, c)| *c)
        .collect();
    let mut errors: Vec<f64> = early.iter().map(|c| (c - c_p).abs() / c_p).collect();
    errors.sort_by(f64::total_cmp);
    let worst = errors.last().copied().unwrap_or(f64::NAN);
    let median = errors.get(errors.len() / 2).copied().unwrap_or(f64::NAN);
    let at_end = series.last().and_then(|(_, c)| *c);
    println!(
        "baseline: contact {contact:.3} s, estimate valid from {first_valid:.3} s ({:.3} s after), \
         error within 1 s of contact: median {:.1} %, largest {:.1} %, at the end {at_end:?} N/m",
        first_valid - contact,
        median * 100.0,
        worst * 100.0
    );
    assert!(first_valid >= contact, "valid before the contact");
    assert!(
        first_valid <= contact + 1.0,
        "valid only {} s after contact",
        first_valid - contact
    );
    // A real-time run's first estimates depend on the host (an episode of late cycles
    // misaligns force and displacement: the largest error here was 0.6-19.7 % over runs); the
    // median and the end are the estimator's. The largest error is asserted on the lockstep
    // runs, where it is the same on any host (tests/processes.rs: 0.4 %).
    assert!(median <= 0.10, "median {:.1} % off c_p", median * 100.0);
    let end = at_end.expect("a valid estimate at the end");
    assert!((end - c_p).abs() / c_p <= 0.10, "{end} N/m at the end");
    passed(s);
}

/// Beyond the paper: the combined controller against the feedback controller, where the
/// nullspace runs out at the end of the line.
#[test]
fn the_combined_controller_bounds_force_and_path_and_returns_to_the_line() {
    let s = experiment();
    let root = repo_root();
    let dir = if s.scratch {
        s.out.join("scratch")
    } else {
        root.join("config/experiments/elastic_band")
    };
    let cfg =
        touchplan_planner::PlannerConfig::load(&dir.join("combined.toml")).expect("combined.toml");
    let path = |name: &str| {
        let i = CONTROLLERS
            .iter()
            .position(|c| *c == name)
            .expect("controller");
        PathMetrics::of(&s.runs[i], s.threshold)
    };
    let (fb, co) = (path("feedback"), path("combined"));
    let co_m = s
        .metrics
        .iter()
        .find(|m| m.label == "combined")
        .expect("combined");
    // the force the task space holds is |F_sen| = F_th + F_lim; the bound (6.5 N with
    // config/experiments/elastic_band/combined.toml) adds 1.5 N for the filter's ~82 ms lag and,
    // in the pipeline, missed deadlines
    let f_th = touchplan_filter::ContactFilterConfig::from_toml_file(
        root.join("config/filter/default.toml"),
    )
    .expect("config/filter/default.toml")
    .threshold_n;
    let bound = f_th + cfg.combined.force_limit + 1.5;
    let (f_fb, f_co) = (
        fb.force_line_end.expect("feedback force at the line's end"),
        co.force_line_end.expect("combined force at the line's end"),
    );
    println!(
        "end of the line: feedback {f_fb:.2} N, combined {f_co:.2} N; combined peak {:.2} N (bound {bound:.1} N); \
         largest path deviation {:.1} mm (bound {:.0} mm); contact ends {:?} s; back within 1 mm {:?} s later",
        co_m.peak_force,
        co.max_deviation * 1e3,
        cfg.combined.max_deviation * 1e3,
        co.contact_end,
        co.back_on_line
    );
    let mut failed = Vec::new();
    let mut check = |ok: bool, what: String| {
        println!("{} {what}", if ok { "ok  " } else { "FAIL" });
        if !ok {
            failed.push(what);
        }
    };
    check(
        f_co < f_fb - 2.0,
        format!("combined {f_co:.2} N at the end of the line < feedback {f_fb:.2} N - 2 N"),
    );
    check(
        co_m.peak_force <= bound,
        format!(
            "combined peak {:.2} N <= bound {bound:.1} N",
            co_m.peak_force
        ),
    );
    check(
        co.max_deviation <= cfg.combined.max_deviation,
        format!(
            "combined path deviation {:.1} mm <= {:.0} mm",
            co.max_deviation * 1e3,
            cfg.combined.max_deviation * 1e3
        ),
    );
    check(
        co.max_deviation > 0.01,
        format!(
            "combined relaxes the line: {:.1} mm",
            co.max_deviation * 1e3
        ),
    );
    check(
        co.back_on_line.is_some_and(|t| t < 1.5),
        format!(
            "combined back within 1 mm of the line {:?} s after the contact",
            co.back_on_line
        ),
    );
    assert!(
        failed.is_empty(),
        "combined controller (output kept in {}):\n{}",
        s.out.display(),
        failed.join("\n")
    );
    passed(s);
}
