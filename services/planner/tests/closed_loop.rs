//! Closed-loop tests on the 9-DOF default model: the planner in a 1 ms loop with ideal
//! velocity-controlled joints and an elastic plane (F_p = c * penetration along the normal).
#![allow(clippy::unwrap_used)]

mod common;

use common::{Plane, Sim, clean_config, link4, nullspace_geometry, q_test};
use nalgebra::Vector3;
use touchplan_planner::feedback::{Phase, SecondOrder};

const C: f64 = 60.0;

/// Starts in contact with F0 and a fixed desired tip position: the force must follow the
/// analytic solution of (30) with T and d until the contact opens.
fn decay_run(kind: &str, f0: f64) -> (Vec<common::Record>, f64) {
    decay_run_dt(kind, f0, 1e-3)
}

fn decay_run_dt(kind: &str, f0: f64, dt: f64) -> (Vec<common::Record>, f64) {
    let cfg = clean_config(kind);
    let q = q_test();
    let mut sim = Sim::new(&cfg, q);
    sim.dt = dt;
    let (n, k_n, _, _) = nullspace_geometry(&sim.chain, &q);
    let rp = sim.contact_point(&sim.link.clone());
    let link = sim.link;
    sim.add_plane(
        0,
        link,
        Plane {
            p0: rp + n * (f0 / C),
            n,
            c: C,
        },
    );
    (sim.run(1.5), k_n)
}

#[test]
fn nullspace_feedback_decays_like_the_second_order_target_dynamics() {
    let f0 = 10.0;
    let (recs, k_n) = decay_run("nullspace", f0);
    assert!(
        k_n > 0.1,
        "the nullspace has authority along the normal: k_n = {k_n}"
    );
    let target = SecondOrder::default();
    let mut worst: f64 = 0.0;
    let mut compared = 0;
    for r in &recs {
        let analytic = target.free_response(f0, r.t);
        if analytic <= 0.0 {
            break; // the analytic force crosses zero: the contact opens here
        }
        worst = worst.max((r.force - analytic).abs());
        compared += 1;
        assert!(
            !r.out.status.limiter_active,
            "limiter must stay out of the comparison"
        );
        assert!(
            r.out.status.task_error < 1e-3,
            "nullspace motion keeps the tip on its path"
        );
    }
    assert!(compared > 200, "compared {compared} samples");
    assert!(worst < 0.02 * f0, "max deviation from (30): {worst} N");
    // the contact then opens and stays open (the integral transition moves link 4 away)
    let tail = &recs[recs.len() - 200..];
    assert!(tail.iter().all(|r| r.force == 0.0));
    assert!(matches!(tail[0].out.status.contacts[0].phase, Phase::Free));
    let t_t = tail[0].out.status.contacts[0].t_t;
    assert!(t_t > 0.0 && t_t <= 1.0, "T_t from eq. (34): {t_t}");
}

#[test]
fn taskspace_and_jointspace_feedback_follow_the_same_dynamics() {
    let f0 = 8.0;
    let target = SecondOrder::default();
    for kind in ["taskspace", "jointspace"] {
        let (recs, _) = decay_run(kind, f0);
        let mut worst: f64 = 0.0;
        for r in recs
            .iter()
            .take_while(|r| target.free_response(f0, r.t) > 0.0)
        {
            worst = worst.max((r.force - target.free_response(f0, r.t)).abs());
        }
        assert!(
            worst < 0.03 * f0,
            "{kind}: max deviation from (30): {worst} N"
        );
        // these controllers leave the task-space path
        let max_err = recs
            .iter()
            .map(|r| r.out.status.task_error)
            .fold(0.0, f64::max);
        assert!(max_err > 1e-2, "{kind}: task error {max_err}");
    }
}

/// Largest per-step change of the command around the release, and the step index.
fn release_step(recs: &[common::Record]) -> (f64, f64) {
    let release = recs
        .iter()
        .position(|r| r.out.status.contacts[0].phase == Phase::Released)
        .expect("the contact opens");
    let f_int = recs[release].out.status.contacts[0].f_int;
    assert!(
        f_int > 0.5,
        "the integrator holds {f_int} N s at the release"
    );
    let around = &recs[release - 5..release + 5];
    let step = around
        .windows(2)
        .map(|w| (w[1].out.q_dot - w[0].out.q_dot).amax())
        .fold(0.0, f64::max);
    (step, f_int)
}

#[test]
fn commanded_velocity_is_continuous_across_the_release() {
    // A continuous output changes per step in proportion to dt; a jump (e.g. resetting the
    // integrator at the release) would not shrink with dt.
    let (coarse, f_int) = release_step(&decay_run_dt("nullspace", 10.0, 1e-3).0);
    let (fine, _) = release_step(&decay_run_dt("nullspace", 10.0, 0.25e-3).0);
    eprintln!("release: step {coarse:.2e} (1 ms), {fine:.2e} (0.25 ms); F_int {f_int:.3} N s");
    assert!(
        fine < 0.4 * coarse,
        "step {coarse} at dt = 1 ms, {fine} at dt = 0.25 ms"
    );
    // and it is small against what a reset would cause: F_int / (T^2 c k_n) |N_w g|
    // (k_n ~ 0.22, |N_w g| = sqrt(k_n) for W = I)
    let reset_jump = f_int / (0.1837f64.powi(2) * 60.0 * 0.22) * 0.22f64.sqrt();
    assert!(
        coarse < 0.05 * reset_jump,
        "step {coarse} vs reset jump {reset_jump}"
    );
}

struct Scenario {
    peak: f64,
    mean: f64,
    max_task_error: f64,
    peak_velocity_sq: f64,
}

/// The paper's experiment in miniature: the tip follows a straight line that drives link 4
/// into an elastic obstacle (c = 60 N/m, raw F_sen, threshold 2 N of eq. (35) applied as the filter stage does).
fn approach(kind: &str) -> Scenario {
    let mut cfg = clean_config(kind);
    cfg.costs.epsilon_lim = 1.0;
    let q = q_test();
    let mut sim = Sim::new(&cfg, q);
    sim.filter_threshold = Some(2.0);
    let (n, _, d, coupling) = nullspace_geometry(&sim.chain, &q);
    assert!(coupling > 0.5);
    let link = link4(&sim.chain);
    let rp = sim.contact_point(&link);
    let w0 = sim
        .chain
        .forward(&q)
        .point(&sim.chain.tip(), &Vector3::zeros());
    // moving the tip along -d pushes link 4 along -n, into an obstacle 2 cm away
    sim.add_plane(
        0,
        link,
        Plane {
            p0: rp - n * 0.02,
            n,
            c: C,
        },
    );
    sim.planner.set_goal(w0 - d * 0.3).unwrap();
    let recs = sim.run(8.0);
    let contact: Vec<&common::Record> = recs.iter().filter(|r| r.t > 1.0).collect();
    Scenario {
        peak: recs.iter().map(|r| r.force).fold(0.0, f64::max),
        mean: contact.iter().map(|r| r.force).sum::<f64>() / contact.len() as f64,
        max_task_error: recs
            .iter()
            .map(|r| r.out.status.task_error)
            .fold(0.0, f64::max),
        peak_velocity_sq: recs
            .iter()
            .map(|r| r.out.q_dot.norm_squared())
            .fold(0.0, f64::max),
    }
}

#[test]
fn baseline_builds_up_force_gradient_reduces_it_feedback_reduces_it_faster() {
    let base = approach("baseline");
    let grad = approach("gradient");
    let null = approach("nullspace");
    eprintln!(
        "peak / mean force: baseline {:.2} / {:.2} N, gradient {:.2} / {:.2} N, nullspace {:.2} / {:.2} N",
        base.peak, base.mean, grad.peak, grad.mean, null.peak, null.mean
    );
    eprintln!(
        "max task error: baseline {:.2e}, gradient {:.2e}, nullspace {:.2e} m; peak q_dot^2: {:.3} {:.3} {:.3}",
        base.max_task_error,
        grad.max_task_error,
        null.max_task_error,
        base.peak_velocity_sq,
        grad.peak_velocity_sq,
        null.peak_velocity_sq
    );
    assert!(
        base.peak > 12.0,
        "baseline tensions the obstacle: {} N",
        base.peak
    );
    assert!(grad.peak < 0.9 * base.peak && grad.mean < 0.8 * base.mean);
    assert!(
        null.mean < 0.6 * grad.mean,
        "feedback reduces the force faster than the gradient"
    );
    assert!(null.peak < grad.peak);
    // all three stay on the task-space path (only the nullspace is used)
    for s in [&base, &grad, &null] {
        assert!(s.max_task_error < 2e-3, "task error {}", s.max_task_error);
    }
    // the faster reduction costs higher joint velocities (the paper's Fig. 7)
    assert!(null.peak_velocity_sq > grad.peak_velocity_sq);
}
