//! Behaviour of the whole `Planner` step on the 9-DOF default model: each extension on its own,
//! multiple contacts, the combined controller, start-up, stale data and bad input.
#![allow(clippy::unwrap_used)]

mod common;

use common::{Plane, Sim, chain, clean_config, link4, nullspace_geometry, q_test};
use nalgebra::Vector3;
use touchplan_kinematics::JointVector;
use touchplan_planner::feedback::Phase;
use touchplan_planner::{
    ContactState, Fault, MAX_JOINTS, Planner, PlannerConfig, PlannerError, PlannerInput,
};

fn input_at(planner: &Planner, q: &JointVector) -> PlannerInput {
    let mut input = planner.input_template();
    input.q = *q;
    input
}

/// `f` as the contact force `F_p` of slot 0 (eq. (35) already applied, as the filter stage does).
fn with_force(mut input: PlannerInput, f: Vector3<f64>) -> PlannerInput {
    input.contacts[0].force = f;
    input.contacts[0].state = ContactState::Fresh;
    input
}

/// A planner started at `q_test`, holding still.
fn planner(cfg: &PlannerConfig) -> Planner {
    let mut p = Planner::new(chain(), cfg).unwrap();
    p.start_from(&q_test(), &JointVector::zeros());
    p
}

#[test]
fn inactive_joints_are_exactly_zero() {
    let q = q_test();
    let (n, ..) = nullspace_geometry(&chain(), &q);
    for kind in [
        "baseline",
        "gradient",
        "nullspace",
        "taskspace",
        "jointspace",
        "combined",
    ] {
        let mut p = planner(&clean_config(kind));
        p.set_goal(Vector3::new(0.5, 0.5, 0.9)).unwrap();
        let mut input = with_force(input_at(&p, &q), n * 10.0);
        for i in 9..MAX_JOINTS {
            input.q[i] = 123.0; // garbage beyond dof is ignored
        }
        for _ in 0..3 {
            let out = p.step(&input);
            assert!(out.status.fault.is_none());
            for i in 9..MAX_JOINTS {
                assert_eq!(out.q_dot[i], 0.0, "{kind}");
                assert_eq!(out.q_cmd[i], 0.0, "{kind}");
            }
        }
    }
}

#[test]
fn the_contact_force_is_used_as_given_eq_35_is_the_filter_stages() {
    let mut p = planner(&clean_config("nullspace"));
    let q = q_test();
    let (n, ..) = nullspace_geometry(&chain(), &q);
    // F_sen = 1.5 N through the filter's eq. (35) with F_th = 2 N: no contact
    let f_p = touchplan_filter::threshold(n * 1.5, 2.0);
    let out = p.step(&with_force(input_at(&p, &q), f_p));
    assert_eq!(out.status.active_contacts, 0, "1.5 N is below F_th = 2 N");
    assert_eq!(out.status.contacts[0].force, 0.0);
    let f_p = touchplan_filter::threshold(n * 5.0, 2.0);
    let out = p.step(&with_force(input_at(&p, &q), f_p));
    assert!(
        (out.status.contacts[0].force - 3.0).abs() < 1e-12,
        "eq. (35): 5 N - 2 N"
    );
    // the planner applies no threshold of its own: 1.5 N given is 1.5 N used
    let out = p.step(&with_force(input_at(&p, &q), n * 1.5));
    assert_eq!(out.status.active_contacts, 1);
    assert!(
        (out.status.contacts[0].force - 1.5).abs() < 1e-12,
        "F_p used as is"
    );
}

#[test]
fn limiter_bounds_every_joint_and_keeps_the_direction() {
    let q = q_test();
    let (n, ..) = nullspace_geometry(&chain(), &q);
    let mut on = clean_config("nullspace");
    on.contact.feedforward = touchplan_planner::config::FeedforwardMode::Off;
    let mut off = on.clone();
    off.limiter.enabled = false;
    let base = planner(&on).step(&input_at(&planner(&on), &q)).q_dot;
    let input = with_force(input_at(&planner(&on), &q), n * 400.0);
    let out_on = planner(&on).step(&input);
    let out_off = planner(&off).step(&input);
    let d_on = out_on.q_dot - base;
    let d_off = out_off.q_dot - base;
    assert!(out_on.status.limiter_active && !out_off.status.limiter_active);
    assert!(
        d_off.amax() > 2.5,
        "unlimited the nullspace velocity is {} rad/s",
        d_off.amax()
    );
    // each joint within 2 rad/s (revolute) / 2 m/s (prismatic), the largest at the limit
    assert!(
        d_on.amax() <= 2.0 + 1e-9 && d_on.amax() > 2.0 - 1e-6,
        "{}",
        d_on.amax()
    );
    // same direction: d_on = s d_off
    let s = out_on.status.limiter_scale;
    assert!((d_on - d_off * s).amax() < 1e-9);
    assert!((out_on.status.contacts[0].u_n - s * out_off.status.contacts[0].u_n).abs() < 1e-9);
    // the end effector is unaffected either way
    let j = chain()
        .forward(&q)
        .jacobian(&chain().tip(), &Vector3::zeros());
    assert!((j * d_on).norm() < 1e-9);
}

#[test]
fn continuous_feedforward_compensates_only_motion_against_the_stored_direction() {
    let q = q_test();
    let (n, _, d, _) = nullspace_geometry(&chain(), &q);
    let contact_velocity = |ff: &str, towards: bool| {
        let mut cfg = clean_config("nullspace");
        cfg.contact.feedforward =
            PlannerConfig::from_toml_str(&format!("[contact]\nfeedforward = \"{ff}\"\n"), "t")
                .unwrap()
                .contact
                .feedforward;
        let mut sim = Sim::new(&cfg, q);
        // one cycle of a light contact, then the contact is gone
        sim.input = with_force(sim.input, n * 0.5);
        sim.step();
        sim.input.contacts[0].force = Vector3::zeros();
        let w0 = sim
            .chain
            .forward(&q)
            .point(&sim.chain.tip(), &Vector3::zeros());
        // the tip moves along -d (link 4 towards the stored obstacle) or +d (away)
        let goal = if towards { w0 - d * 0.2 } else { w0 + d * 0.2 };
        sim.planner.set_goal(goal).unwrap();
        let recs = sim.run(1.5);
        let last = recs.last().unwrap();
        assert_eq!(last.out.status.contacts[0].phase, Phase::Free);
        let jp = sim
            .chain
            .forward(&sim.q)
            .jacobian(&link4(&sim.chain), &Vector3::zeros());
        (n.dot(&(jp * last.out.q_dot)), last.out.status.task_error)
    };
    let (plain_in, _) = contact_velocity("contact_only", true);
    let (cont_in, err) = contact_velocity("continuous", true);
    let (plain_out, _) = contact_velocity("contact_only", false);
    let (cont_out, _) = contact_velocity("continuous", false);
    assert!(
        plain_in < -0.03,
        "without memory link 4 moves into the old contact: {plain_in}"
    );
    assert!(
        cont_in.abs() < 0.05 * plain_in.abs(),
        "compensated: {cont_in} vs {plain_in}"
    );
    assert!(err < 1e-3, "by nullspace motion only: task error {err}");
    assert!(plain_out > 0.03);
    assert!(
        (cont_out - plain_out).abs() < 0.02 * plain_out,
        "away: untouched ({cont_out} vs {plain_out})"
    );
}

#[test]
fn stale_contact_keeps_the_trajectory_and_takes_the_no_contact_path() {
    let q = q_test();
    let (n, ..) = nullspace_geometry(&chain(), &q);
    let cfg = clean_config("nullspace");
    let mut p = planner(&cfg);
    p.set_goal(Vector3::new(0.6, 0.75, 0.7)).unwrap();
    let input = with_force(input_at(&p, &q), n * 8.0);
    let first = p.step(&input);
    assert_eq!(first.status.active_contacts, 1);
    let mut stale = input;
    stale.contacts[0].state = ContactState::Stale;
    let out = p.step(&stale);
    assert_eq!(out.status.stale_contacts, 1);
    assert_eq!(
        out.status.active_contacts, 0,
        "no new force from stale data"
    );
    assert_eq!(out.status.contacts[0].state, ContactState::Stale);
    assert_eq!(out.status.contacts[0].phase, Phase::Released);
    assert!(
        out.status.contacts[0].f_int > 0.0,
        "the integrator decays, it is not dropped"
    );
    // the trajectory goes on
    let mut reference = planner(&cfg);
    reference.set_goal(Vector3::new(0.6, 0.75, 0.7)).unwrap();
    reference.step(&input_at(&reference, &q));
    let r2 = reference.step(&input_at(&reference, &q));
    assert_eq!(out.w_d, r2.w_d);
}

#[test]
fn multiple_contacts_sum_their_contributions() {
    let q = q_test();
    let c = chain();
    let l4 = link4(&c);
    let l6 = c.link("link6").unwrap();
    let mut cfg = clean_config("nullspace");
    cfg.limiter.enabled = false;
    cfg.contacts
        .push(touchplan_planner::config::ContactSlotConfig {
            link: "link6".into(),
            point: [0.1, 0.0, 0.0],
            point_from_sensor: false,
        });
    let make = || {
        let mut p = Planner::new(chain(), &cfg).unwrap();
        p.start_from(&q, &JointVector::zeros());
        p
    };
    let template = make().input_template();
    assert_eq!(template.contacts[0].link, l4);
    assert_eq!(template.contacts[1].link, l6);
    assert_eq!(template.contacts[1].point, Vector3::new(0.1, 0.0, 0.0));
    let mut input = template;
    input.q = q;
    let none = make().step(&input).q_dot;
    let mut a = input;
    a.contacts[0].state = ContactState::Fresh;
    a.contacts[0].force = Vector3::new(0.0, 3.0, 4.0);
    let mut b = input;
    b.contacts[1].state = ContactState::Fresh;
    b.contacts[1].force = Vector3::new(-2.0, 1.0, 0.5);
    let mut both = a;
    both.contacts[1] = b.contacts[1];
    let qa = make().step(&a).q_dot - none;
    let qb = make().step(&b).q_dot - none;
    let out = make().step(&both);
    assert_eq!(out.status.active_contacts, 2);
    assert!((out.q_dot - none - qa - qb).amax() < 1e-12);
    assert!(qa.amax() > 1e-3 && qb.amax() > 1e-3);
}

#[test]
fn combined_controller_relaxes_the_path_only_where_the_nullspace_runs_out() {
    let q = q_test();
    let c = chain();
    // the direction in which the nullspace has (almost) no authority
    let f = c.forward(&q);
    let jw = f.jacobian(&c.tip(), &Vector3::zeros());
    let jp = f.jacobian(&link4(&c), &Vector3::zeros());
    let r = touchplan_planner::rmrc::Resolved::new(
        &jw,
        &touchplan_planner::active_mask(9),
        &Default::default(),
    )
    .unwrap();
    let e = (jp * r.nullspace() * jp.transpose()).symmetric_eigen();
    let n_weak = e.eigenvectors.column(e.eigenvalues.imin()).into_owned();
    let n_strong = e.eigenvectors.column(e.eigenvalues.imax()).into_owned();
    let run = |kind: &str, n: Vector3<f64>, f0: f64, seconds: f64| {
        let mut cfg = clean_config(kind);
        cfg.combined.max_deviation = 0.5; // room enough for the limit here
        let mut sim = Sim::new(&cfg, q);
        let rp = sim.contact_point(&sim.link.clone());
        let link = sim.link;
        sim.add_plane(
            0,
            link,
            Plane {
                p0: rp + n * (f0 / 60.0),
                n,
                c: 60.0,
            },
        );
        (sim.run(seconds), cfg)
    };
    // below the limit (F_lim = 3 N here, the force given as F_p) where the nullspace has
    // authority: identical to the nullspace controller, no task-space input
    let (strong_c, _) = run("combined", n_strong, 2.9, 1.0);
    let (strong_n, _) = run("nullspace", n_strong, 2.9, 1.0);
    for (a, b) in strong_c.iter().zip(&strong_n) {
        assert!((a.out.q_dot - b.out.q_dot).amax() < 1e-12, "t = {}", a.t);
        assert!(!a.out.status.task_relaxed && a.out.status.contacts[0].u_t == 0.0);
    }
    // above it, the task space adds only what makes the excess decay at least with T_r: the
    // force is never above the nullspace controller's, the path hardly relaxed
    let (strong_c, _) = run("combined", n_strong, 6.0, 1.0);
    let (strong_n, _) = run("nullspace", n_strong, 6.0, 1.0);
    for (a, b) in strong_c.iter().zip(&strong_n) {
        assert!(
            a.force <= b.force + 1e-9,
            "t = {}: {} > {}",
            a.t,
            a.force,
            b.force
        );
    }
    let err = strong_c
        .iter()
        .map(|r| r.out.status.task_error)
        .fold(0.0, f64::max);
    assert!(err < 0.01, "{err} m");
    // along the weak direction the nullspace cannot; the task space holds the force at the
    // limit (F_lim = 3 N after the threshold: 5 N here) within the deviation bound
    let (weak_c, cfg) = run("combined", n_weak, 10.0, 2.0);
    let (weak_n, _) = run("nullspace", n_weak, 10.0, 2.0);
    let at = |recs: &[common::Record], t: f64| recs.iter().find(|r| r.t >= t).unwrap().force;
    let limit = cfg.combined.force_limit; // the plane's force goes in as F_p
    eprintln!(
        "force at 1.9 s: combined {:.2} N (limit {limit} N as F_p), nullspace {:.2} N",
        at(&weak_c, 1.9),
        at(&weak_n, 1.9)
    );
    assert!(
        at(&weak_n, 1.9) > limit + 1.0,
        "the nullspace alone stays well above the limit"
    );
    assert!(
        (at(&weak_c, 1.9) - limit).abs() < 0.3,
        "combined holds the force at the limit: {:.2} N",
        at(&weak_c, 1.9)
    );
    let max_err = weak_c
        .iter()
        .map(|r| r.out.status.task_error)
        .fold(0.0, f64::max);
    assert!(max_err > 0.02, "the path is relaxed: {max_err} m");
    assert!(
        max_err <= cfg.combined.max_deviation * 1.02,
        "within the bound: {max_err} m"
    );
    assert!(weak_c.iter().any(|r| r.out.status.task_relaxed));
}

#[test]
fn combined_controller_holds_its_relaxation_through_stale_data() {
    let q = q_test();
    let c = chain();
    let f = c.forward(&q);
    let jw = f.jacobian(&c.tip(), &Vector3::zeros());
    let jp = f.jacobian(&link4(&c), &Vector3::zeros());
    let r = touchplan_planner::rmrc::Resolved::new(
        &jw,
        &touchplan_planner::active_mask(9),
        &Default::default(),
    )
    .unwrap();
    let e = (jp * r.nullspace() * jp.transpose()).symmetric_eigen();
    let n_weak = e.eigenvectors.column(e.eigenvalues.imin()).into_owned();
    let mut sim = Sim::new(&clean_config("combined"), q);
    let rp = sim.contact_point(&sim.link.clone());
    let link = sim.link;
    sim.add_plane(
        0,
        link,
        Plane {
            p0: rp + n_weak * (10.0 / 60.0),
            n: n_weak,
            c: 60.0,
        },
    );
    let held = sim.run(1.5).last().unwrap().out;
    assert!(held.status.task_relaxed);
    // 30 cycles of stale contact data: the relaxation is held, the tip does not spring back
    sim.planes.clear();
    sim.input.contacts[0].state = ContactState::Stale;
    let mut last = held;
    for _ in 0..30 {
        sim.input.dt = 1e-3;
        sim.input.q = sim.q;
        sim.input.q_dot = sim.q_dot;
        last = sim.planner.step(&sim.input);
        sim.q += last.q_dot * 1e-3;
        sim.q_dot = last.q_dot;
        assert!(last.status.task_relaxed, "held while stale");
    }
    let (e0, e1) = (held.status.task_error, last.status.task_error);
    assert!((e1 - e0).abs() < 0.1 * e0, "task error {e0} -> {e1}");
    // fresh data without contact: it lets go
    sim.input.contacts[0].state = ContactState::Fresh;
    sim.input.contacts[0].force = Vector3::zeros();
    let free = sim.planner.step(&sim.input);
    assert!(!free.status.task_relaxed);
}

#[test]
fn combined_controller_keeps_the_deviation_bound_and_returns_to_the_path() {
    let q = q_test();
    let c = chain();
    let f = c.forward(&q);
    let jw = f.jacobian(&c.tip(), &Vector3::zeros());
    let jp = f.jacobian(&link4(&c), &Vector3::zeros());
    let r = touchplan_planner::rmrc::Resolved::new(
        &jw,
        &touchplan_planner::active_mask(9),
        &Default::default(),
    )
    .unwrap();
    let e = (jp * r.nullspace() * jp.transpose()).symmetric_eigen();
    let n_weak = e.eigenvectors.column(e.eigenvalues.imin()).into_owned();
    let mut cfg = clean_config("combined");
    cfg.combined.max_deviation = 0.02; // too little to reach the force limit
    let mut sim = Sim::new(&cfg, q);
    let rp = sim.contact_point(&sim.link.clone());
    let link = sim.link;
    sim.add_plane(
        0,
        link,
        Plane {
            p0: rp + n_weak * (20.0 / 60.0),
            n: n_weak,
            c: 60.0,
        },
    );
    let recs = sim.run(1.5);
    let largest = recs
        .iter()
        .map(|r| r.out.status.task_error)
        .fold(0.0, f64::max);
    assert!(
        largest <= 0.02 * 1.02,
        "deviation {largest} m, bound 0.02 m"
    );
    assert!(largest > 0.015, "the bound is used: {largest} m");
    assert!(recs.last().unwrap().out.status.relax_scale < 1.0);
    assert!(
        recs.last().unwrap().force > 10.0,
        "the force stays above the limit"
    );
    // the obstacle goes away: back on the path (drift compensation, e^(-beta t))
    sim.planes.clear();
    sim.input.contacts[0].force = Vector3::zeros();
    let back = sim.run(1.0);
    let t_back = back
        .iter()
        .position(|r| r.out.status.task_error < 1e-3)
        .expect("back on the path") as f64
        * 1e-3;
    assert!(t_back < 0.6, "back within 1 mm after {t_back} s");
    assert!(back.last().unwrap().out.status.task_error < 1e-4);
    assert!(!back.last().unwrap().out.status.task_relaxed);
}

#[test]
fn start_from_mid_motion_has_no_velocity_jump() {
    let q = q_test();
    let cfg = clean_config("nullspace");
    let mut sim = Sim::new(&cfg, q);
    sim.planner.set_goal(Vector3::new(0.4, 0.6, 0.9)).unwrap();
    sim.run(3.0);
    let before = sim.q_dot;
    let c = chain();
    let jw = c.forward(&sim.q).jacobian(&c.tip(), &Vector3::zeros());
    assert!((jw * before).norm() > 0.05, "moving");
    // a new planner (restart of the stage) takes over from the current joint state
    let mut fresh = Planner::new(chain(), &cfg).unwrap();
    fresh.start_from(&sim.q, &before);
    let mut input = input_at(&fresh, &sim.q);
    input.q_dot = before;
    let out = fresh.step(&input);
    assert!(
        (jw * out.q_dot - jw * before).norm() < 0.01 * (jw * before).norm(),
        "task velocity continues"
    );
    assert_eq!(*fresh.q_cmd(), sim.q + out.q_dot * 1e-3);
    // and comes to rest by itself
    let mut q2 = sim.q;
    let mut last = out;
    for _ in 0..5000 {
        input.q = q2;
        input.q_dot = last.q_dot;
        last = fresh.step(&input);
        q2 += last.q_dot * 1e-3;
    }
    assert!(last.q_dot.amax() < 1e-6 && last.status.trajectory_done);
}

#[test]
fn bad_input_commands_zero_and_says_why() {
    let q = q_test();
    let mut p = planner(&clean_config("nullspace"));
    let mut input = input_at(&p, &q);
    input.q[3] = f64::NAN;
    let out = p.step(&input);
    assert_eq!(out.status.fault, Some(Fault::BadJointState));
    assert_eq!(out.q_dot, JointVector::zeros());
    let mut input = input_at(&p, &q);
    input.dt = 0.0;
    assert_eq!(p.step(&input).status.fault, Some(Fault::BadDt));
    input.dt = 1.0;
    assert_eq!(p.step(&input).status.fault, Some(Fault::BadDt));
    // a NaN force is ignored for that contact, not propagated
    let input = with_force(input_at(&p, &q), Vector3::new(f64::NAN, 1.0, 0.0));
    let out = p.step(&input);
    assert!(out.status.fault.is_none() && out.q_dot.iter().all(|x| x.is_finite()));
    assert_eq!(out.status.active_contacts, 0);
}

#[test]
fn config_names_are_checked_against_the_model() {
    let mut cfg = PlannerConfig::default();
    cfg.rmrc.weights.insert("elbow".into(), 2.0);
    let err = Planner::new(chain(), &cfg).err().unwrap();
    assert!(matches!(err, PlannerError::UnknownName { .. }));
    assert_eq!(
        err.to_string(),
        "rmrc.weights.elbow: joint \"elbow\" is not in the robot model"
    );
    let mut cfg = PlannerConfig::default();
    cfg.contacts[0].link = "link44".into();
    let err = Planner::new(chain(), &cfg).err().unwrap();
    assert!(
        err.to_string()
            .starts_with("contacts[0].link: link \"link44\""),
        "{err}"
    );
    // a weight changes the solution: a heavy lift is used less
    let mut heavy = clean_config("baseline");
    heavy.rmrc.weights.insert("joint1".into(), 100.0);
    let q = q_test();
    let mut a = planner(&clean_config("baseline"));
    let mut b = planner(&heavy);
    let goal = Vector3::new(0.6, 0.75, 0.9);
    a.set_goal(goal).unwrap();
    b.set_goal(goal).unwrap();
    for _ in 0..500 {
        a.step(&input_at(&a, &q));
        b.step(&input_at(&b, &q));
    }
    let (qa, qb) = (
        a.step(&input_at(&a, &q)).q_dot,
        b.step(&input_at(&b, &q)).q_dot,
    );
    assert!(
        qb[0].abs() < 0.1 * qa[0].abs(),
        "lift {} vs {}",
        qb[0],
        qa[0]
    );
}

#[test]
fn the_sensor_contact_point_replaces_the_configured_one_only_where_configured() {
    let q = q_test();
    let (n, ..) = nullspace_geometry(&chain(), &q);
    let p = Vector3::new(0.04, 0.05, 0.0); // a point on the cover, link frame
    let step = |cfg: &PlannerConfig, point: Vector3<f64>, sensor: Option<Vector3<f64>>| {
        let mut pl = planner(cfg);
        let mut input = with_force(input_at(&pl, &q), n * 6.0);
        input.contacts[0].point = point;
        input.contacts[0].sensor_point = sensor;
        pl.step(&input)
    };
    let plain = clean_config("nullspace");
    let mut from_sensor = plain.clone();
    from_sensor.contacts[0].point_from_sensor = true;
    // the sensor's point in place of r_p: the same as configuring that point
    let a = step(&from_sensor, Vector3::zeros(), Some(p));
    let b = step(&plain, p, None);
    assert!((a.q_dot - b.q_dot).amax() < 1e-15);
    assert_eq!(a.status.contacts[0].k_n, b.status.contacts[0].k_n);
    // not configured: the sensor's point is ignored (the paper: the centre of link 4)
    let c = step(&plain, Vector3::zeros(), Some(p));
    let d = step(&plain, Vector3::zeros(), None);
    assert!((c.q_dot - d.q_dot).amax() < 1e-15);
    assert!((a.q_dot - d.q_dot).amax() > 1e-6, "the point matters");
    // configured, but nothing reported (or not finite): the configured point
    let e = step(&from_sensor, Vector3::zeros(), None);
    let f = step(
        &from_sensor,
        Vector3::zeros(),
        Some(Vector3::new(f64::NAN, 0.0, 0.0)),
    );
    assert!((e.q_dot - d.q_dot).amax() < 1e-15 && (f.q_dot - d.q_dot).amax() < 1e-15);
}
