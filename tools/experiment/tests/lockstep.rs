//! The elastic-band scene on the in-process lockstep loop (touchplan_experiment::lockstep: the
//! stages' libraries wired as the stage binaries wire them, virtual time): the online stiffness
//! estimate against the sim's band stiffness c_p, and the combined controller.

use std::path::{Path, PathBuf};
use touchplan_experiment::lockstep::{Event, Scene, Trace, run};
use touchplan_ipc::SimControl;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("root")
}

fn scene(planner: &str, seconds: f64) -> Scene {
    let dir = "config/experiments/elastic_band";
    Scene::load(
        &root(),
        Path::new(&format!("{dir}/sim.toml")),
        Path::new(&format!("{dir}/{planner}.toml")),
        Path::new(&format!("{dir}/goal.toml")),
        seconds,
    )
    .expect("scene")
}

/// First time the tactile force of module 0 exceeds `level` (s after the goal).
fn first_above(tr: &Trace, level: f64) -> f64 {
    tr.samples
        .iter()
        .find(|s| s.force[0] > level)
        .map(|s| s.t)
        .expect("a contact")
}

/// The estimate (eq. (28)'s c, RLS) against the sim's band stiffness, three values of c_p: the
/// baseline run (eq. (8)) pushes into the band, so the contact is excited from its start.
#[test]
fn the_stiffness_estimate_finds_the_bands_c_p_within_a_second_of_contact() {
    for c_p in [60.0, 30.0, 120.0] {
        let mut s = scene("baseline", 4.0);
        s.sim.scene.band.stiffness_n_per_m = c_p;
        let tr = run(&s).expect("run");
        let f_th = s.filter.threshold_n;
        let contact = first_above(&tr, f_th);
        let valid_at = tr
            .samples
            .iter()
            .find(|x| x.status.contacts[0].stiffness.is_some())
            .map(|x| x.t)
            .expect("a valid estimate");
        let mut worst: f64 = 0.0;
        for x in &tr.samples {
            let est = x.status.contacts[0].stiffness;
            if x.t < contact {
                assert!(
                    est.is_none(),
                    "c_p {c_p}: valid before the contact at {} s",
                    x.t
                );
            }
            if let Some(c) = est
                && x.t <= contact + 1.0
            {
                worst = worst.max((c - c_p).abs() / c_p);
            }
        }
        let end = tr
            .samples
            .last()
            .and_then(|x| x.status.contacts[0].stiffness);
        println!(
            "c_p {c_p:5.1} N/m: contact {contact:.3} s, valid {:.3} s later, largest error in the first second {:.1} %, estimate at {:.1} s {:?}",
            valid_at - contact,
            worst * 100.0,
            tr.samples.last().map_or(0.0, |x| x.t),
            end
        );
        assert!(
            valid_at <= contact + 1.0,
            "c_p {c_p}: valid only {} s after contact",
            valid_at - contact
        );
        assert!(worst <= 0.10, "c_p {c_p}: {:.1} % off", worst * 100.0);
    }
}

/// The band taken out (`SimControl::OBSTACLE` off, every band) at `t` s after the goal.
fn band_out(t: f64) -> Event {
    Event {
        after_goal_s: t,
        control: SimControl {
            op: SimControl::OBSTACLE,
            target: u32::MAX,
            value: [0.0; 6],
            ..Default::default()
        },
    }
}

/// The combined controller where the nullspace runs out at the end of the line: the force at
/// the end of the line below the feedback controller's, never above its bound, the path
/// deviation within its bound, and back on the line (< 1 mm) after the contact is gone.
#[test]
fn the_combined_controller_bounds_the_force_and_returns_to_the_line() {
    let release = 6.8;
    let fb = run(&scene("feedback", 8.0)).expect("feedback");
    let mut s = scene("combined", 8.0);
    s.events.push(band_out(release));
    let cfg = s.planner.clone();
    let f_th = s.filter.threshold_n;
    let co = run(&s).expect("combined");
    // the force the controller holds: |F_sen| = F_th + F_lim; the bound (6.5 N) adds 1.5 N for the
    // filter's ~82 ms lag
    let bound = f_th + cfg.combined.force_limit + 1.5;
    let window = |tr: &Trace, a: f64, b: f64| {
        let v: Vec<f64> = tr
            .samples
            .iter()
            .filter(|x| x.t >= a && x.t < b)
            .map(|x| x.force[0])
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let (fb_end, co_end) = (
        window(&fb, release - 0.2, release),
        window(&co, release - 0.2, release),
    );
    let peak = co.samples.iter().map(|x| x.force[0]).fold(0.0, f64::max);
    let dev = co
        .samples
        .iter()
        .map(|x| x.line_deviation)
        .fold(0.0, f64::max);
    let task = co
        .samples
        .iter()
        .map(|x| x.status.task_error)
        .fold(0.0, f64::max);
    let gone = co
        .samples
        .iter()
        .find(|x| x.t >= release && x.force[0] < 0.5)
        .map(|x| x.t)
        .expect("the contact ends");
    let back = co
        .samples
        .iter()
        .rposition(|x| x.line_deviation >= 1e-3)
        .map(|i| co.samples[i + 1].t)
        .expect("left the line");
    println!(
        "force at the end of the line: feedback {fb_end:.2} N, combined {co_end:.2} N (bound {bound:.1} N, peak {peak:.2} N); \
         largest deviation {:.1} mm (|w_d - w| {:.1} mm, bound {:.0} mm); back within 1 mm {:.3} s after the contact ended",
        dev * 1e3,
        task * 1e3,
        cfg.combined.max_deviation * 1e3,
        back - gone
    );
    assert!(
        co_end < fb_end - 2.0,
        "combined {co_end} N vs feedback {fb_end} N"
    );
    assert!(peak <= bound, "peak {peak} N above the bound {bound} N");
    assert!(task <= cfg.combined.max_deviation, "task error {task} m");
    assert!(dev > 0.01, "the line is relaxed: {dev} m");
    assert!(
        back > gone && back - gone < 1.0,
        "back on the line {} s after the contact",
        back - gone
    );
    assert!(co.samples.iter().any(|x| x.status.task_relaxed));
    assert!(!co.samples.last().expect("samples").status.task_relaxed);
}

/// Two contacts at once (Sec. IV-F): bands on link 4 and link 6, one controller per contact.
/// Both forces are reduced against the baseline, both contacts happen at the same time, and
/// each slot's controller acts on its own contact.
#[test]
fn two_contacts_at_once_both_forces_reduced() {
    let root = root();
    let cfg = touchplan_experiment::ExperimentConfig::load(
        &root.join("config/experiments/elastic_band.toml"),
    )
    .expect("experiment file");
    let two = cfg.two_contacts.expect("the two-contact scene");
    let f_th = cfg.threshold_n;
    let mut results = Vec::new();
    for c in &two.controllers {
        let s = Scene::load(
            &root,
            &two.sim_config,
            &c.planner_config,
            &cfg.goal,
            two.duration_s,
        )
        .expect("scene");
        assert_eq!(s.modules.len(), 2);
        let tr = run(&s).expect("run");
        let m = touchplan_experiment::two_contacts::TwoContactsMetrics::of(&c.name, &tr, f_th);
        let second_active = tr
            .samples
            .iter()
            .any(|x| x.status.contacts[1].force > 0.0 && x.status.contacts[1].k_n > 0.0);
        println!(
            "{:>9}: peak link 4 {:6.2} N, link 6 {:6.2} N; end {:6.2} / {:6.2} N; both in contact {:.2} s; deviation {:.1} mm; second controller active {second_active}",
            m.label,
            m.peak[0],
            m.peak[1],
            m.end[0],
            m.end[1],
            m.both_in_contact,
            m.max_deviation * 1e3
        );
        results.push((m, second_active));
    }
    let base = &results[0].0;
    assert_eq!(base.label, "baseline");
    assert!(base.peak[0] > 20.0 && base.peak[1] > 20.0, "{base:?}");
    assert!(base.both_in_contact > 3.0, "{base:?}");
    for (m, active) in &results[1..] {
        assert!(
            m.both_in_contact > 0.05,
            "{}: the two contacts at once",
            m.label
        );
        assert!(*active, "{}: the second slot's controller acts", m.label);
        for k in 0..2 {
            assert!(
                m.peak[k] < 0.5 * base.peak[k] && m.end[k] < 0.5 * base.end[k],
                "{}: module {k}: peak {:.2} N end {:.2} N vs baseline {:.2} N / {:.2} N",
                m.label,
                m.peak[k],
                m.end[k],
                base.peak[k],
                base.end[k]
            );
        }
    }
}

/// `[stiffness] use_for_gains`: the feedback controller on a band twice as stiff as its design
/// value c = 60 N/m takes the valid estimate (once the contact at the end of the line excites
/// it) as c of eq. (31), and the run is no worse than with the design value (the
/// force at the end of the line is the nullspace's limit either way).
#[test]
fn a_valid_estimate_can_replace_the_design_stiffness_in_the_gains() {
    let mut s = scene("feedback", 8.0);
    s.sim.scene.band.stiffness_n_per_m = 120.0;
    s.planner.stiffness.use_for_gains = true;
    let tr = run(&s).expect("run");
    let used: Vec<f64> = tr
        .samples
        .iter()
        .filter(|x| x.status.contacts[0].stiffness.is_some())
        .map(|x| x.status.contacts[0].stiffness_used)
        .collect();
    let before = tr
        .samples
        .iter()
        .find(|x| x.status.contacts[0].stiffness.is_none() && x.status.contacts[0].force > 0.0)
        .map(|x| x.status.contacts[0].stiffness_used);
    let peak = tr.samples.iter().map(|x| x.force[0]).fold(0.0, f64::max);
    println!(
        "c_p 120 N/m: design c used before the estimate {before:?}, estimate used {:?} .. {:?}, peak {peak:.2} N",
        used.first(),
        used.last()
    );
    assert_eq!(before, Some(60.0));
    if std::env::var("LOCKSTEP_TRACE").is_ok() {
        for x in tr.samples.iter().step_by(100) {
            let c = &x.status.contacts[0];
            println!(
                "  t {:.2} F {:.2} est {:?} raw {:.1} qd2 {:.3}",
                x.t, x.force[0], c.stiffness, c.stiffness_used, x.q_dot_sq
            );
        }
    }
    assert!(used.len() > 1, "a valid estimate");
    // taken from the cycle after the estimate became valid
    for c in &used[1..] {
        assert!((c - 120.0).abs() < 12.0, "used {c}");
    }
    let mut plain = scene("feedback", 8.0);
    plain.sim.scene.band.stiffness_n_per_m = 120.0;
    let peak_plain = run(&plain)
        .expect("run")
        .samples
        .iter()
        .map(|x| x.force[0])
        .fold(0.0, f64::max);
    println!("peak with the design c: {peak_plain:.2} N");
    assert!(peak < peak_plain + 1.0, "{peak} N vs {peak_plain} N");
}
