//! Scene exploration (not a check): `LOCKSTEP_CTRL` (comma list of planner files in
//! config/experiments/elastic_band/), `LOCKSTEP_T` (s after the goal), `LOCKSTEP_OFF` (band out
//! at s after the goal), `LOCKSTEP_TRACE` (print every 0.25 s).

use std::path::{Path, PathBuf};
use touchplan_experiment::lockstep::{Event, Scene, run};
use touchplan_ipc::SimControl;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("root")
}

#[test]
#[ignore = "exploration tool: LOCKSTEP_* environment variables"]
fn explore() {
    let root = root();
    let ctrls = std::env::var("LOCKSTEP_CTRL").unwrap_or("baseline,feedback,combined".into());
    let t: f64 = std::env::var("LOCKSTEP_T").map_or(8.0, |v| v.parse().expect("T"));
    let sim =
        std::env::var("LOCKSTEP_SIM").unwrap_or("config/experiments/elastic_band/sim.toml".into());
    for c in ctrls.split(',') {
        let mut scene = Scene::load(
            &root,
            Path::new(&sim),
            Path::new(&format!(
                "config/experiments/elastic_band/{}{c}.toml",
                std::env::var("LOCKSTEP_DIR").unwrap_or_default()
            )),
            Path::new("config/experiments/elastic_band/goal.toml"),
            t,
        )
        .expect("scene");
        if let Ok(off) = std::env::var("LOCKSTEP_OFF") {
            scene.events.push(Event {
                after_goal_s: off.parse().expect("off"),
                control: SimControl {
                    op: SimControl::OBSTACLE,
                    target: 99,
                    value: [0.0; 6],
                    ..Default::default()
                },
            });
        }
        if std::env::var("LOCKSTEP_DRY").is_ok() {
            scene.sim.scene.band.enabled = false;
        }
        let tr = run(&scene).expect("run");
        if let Ok(links) = std::env::var("LOCKSTEP_LINKS") {
            let chain = &scene.sim.chain;
            for name in links.split(',') {
                let l = chain.link(name).expect("link");
                for x in tr.samples.iter().step_by(
                    std::env::var("LOCKSTEP_STEP").map_or(500, |v| v.parse().expect("step")),
                ) {
                    let f = chain.forward(&x.q);
                    let p = f.isometry(&l);
                    let a = p.rotation * nalgebra::Vector3::x();
                    println!(
                        "  {name} t {:4.1} centre ({:.3}, {:.3}, {:.3}) axis ({:.2}, {:.2}, {:.2})",
                        x.t, p.translation.x, p.translation.y, p.translation.z, a.x, a.y, a.z
                    );
                }
            }
        }
        let peak = tr.samples.iter().map(|s| s.force[0]).fold(0.0, f64::max);
        let peak1 = tr.samples.iter().map(|s| s.force[1]).fold(0.0, f64::max);
        let dev = tr
            .samples
            .iter()
            .map(|s| s.line_deviation)
            .fold(0.0, f64::max);
        let qd = tr.samples.iter().map(|s| s.q_dot_sq).fold(0.0, f64::max);
        let end = tr.samples.last().expect("samples");
        println!(
            "{c:>9}: peak {peak:6.2} N (module 1 {peak1:6.2}) end {:6.2} N dev {:.4} m qd2 {qd:.3} end dev {:.5}",
            end.force[0], dev, end.line_deviation
        );
        if std::env::var("LOCKSTEP_TRACE").is_ok() {
            for s in tr.samples.iter().step_by(250) {
                let c0 = &s.status.contacts[0];
                println!(
                    "  t {:5.2} F {:6.2} {:6.2} true {:6.2} dev {:.4} e {:.4} k_n {:.4} auth {:.3} u_t {:8.4} relax {} c_hat {:?} qd2 {:.3}",
                    s.t,
                    s.force[0],
                    s.force[1],
                    s.force_true[0],
                    s.line_deviation,
                    s.status.task_error,
                    c0.k_n,
                    c0.nullspace_authority,
                    c0.u_t,
                    s.status.task_relaxed,
                    c0.stiffness.map(|c| (c * 10.0).round() / 10.0),
                    s.q_dot_sq
                );
            }
        }
    }
}

/// A recording's force around its peak (not a check): `LOCKSTEP_MCAP=file.mcap`.
#[test]
#[ignore = "exploration tool: LOCKSTEP_MCAP"]
fn peak_of_a_recording() {
    let path = std::env::var("LOCKSTEP_MCAP").expect("LOCKSTEP_MCAP");
    let run = touchplan_report::load_run(&path, "x").expect("recording");
    let (i, peak) = run
        .force
        .v
        .iter()
        .enumerate()
        .fold((0, 0.0), |a, (i, v)| if *v > a.1 { (i, *v) } else { a });
    let t = run.force.t[i];
    println!("peak {peak:.2} N at {t:.3} s");
    for (tt, v) in run.force.t.iter().zip(&run.force.v) {
        if (tt - t).abs() < 0.3 {
            println!("  {tt:.3} {v:.2}");
        }
    }
    for (tt, v) in run
        .contact_force
        .t
        .iter()
        .zip(&run.contact_force.v)
        .step_by(10)
    {
        if (tt - t).abs() < 0.3 {
            println!("  filtered {tt:.3} {v:.2}");
        }
    }
}
