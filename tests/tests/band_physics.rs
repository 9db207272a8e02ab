//! The paper's elastic-band experiment (Schuetz et al., Sec. V) in one process, faster than real
//! time: the stages' libraries wired together exactly as the stage binaries wire them, without
//! IPC, one 1 ms cycle after the other.
//!
//! ```text
//! ethercat Cycle::prepare(k, command k-1) -> ProcessDataOut k
//!   -> touchplan_sim::Sim::step (drives, band, tactile sensor model) -> ProcessDataIn k + CAN
//!   -> ethercat Cycle::finish -> JointState k
//! CAN frames -> tactile TactileStage::step (orientation from the newest joint state)
//!   -> TactileSample (every 4th exchange)
//! filter ContactStage::step(JointState k, newest sample) -> ContactForce k   (eq. (35))
//! planner PlannerStage::step(JointState k, ContactForce k) -> JointCommand k -> applied at k+1
//! ```
//!
//! The tactile, filter and planner steps are the stages' own `CycleStep` implementations, the
//! ones their binaries run (nothing of a main is copied here); the messages between them are
//! stamped as their publishers would ([`Stamp`]), with the virtual time; the goal is a
//! `TaskGoal` offered as from `planner/goal`.
//!
//! The scene is `config/experiments/elastic_band/` (README.md there): sim.toml (start
//! configuration and band), baseline.toml / gradient.toml / feedback.toml (controllers eq. (8),
//! eq. (14), eq. (31) with the extensions of IV-E), goal.toml (the end-effector line).
//!
//! The findings of the paper's Sec. V asserted here (tolerances in [`findings_hold`]):
//! the baseline (eq. (8)) tensions the band past 20 N; the gradient approach (eq. (14)) and the
//! nullspace feedback controller (eq. (31)) keep it under 15 N; the feedback controller brings
//! the force down sooner (time from first contact to the peak and from first contact until the
//! force is back under 10 N), with higher joint velocities (peak q_dot^T q_dot, Fig. 7); neither
//! removes the contact (force at the end above F_th); the end effector stays on its line with
//! the nullspace controllers (< 5 mm).
//!
//! Run `cargo test -p touchplan-tests --test band_physics -- --nocapture` for the table.

use nalgebra::Vector3;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use touchplan_ethercat::backend::ExchangeStatus;
use touchplan_ethercat::config::EthercatConfig;
use touchplan_ethercat::cycle::{Cycle, CycleConfig};
use touchplan_filter::ContactFilterConfig;
use touchplan_filter::stage::{ContactStage, FilterInputs, FilterOutputs};
use touchplan_ipc::{
    DriveOutputs, JointCommand, JointState, MAX_JOINTS, PowerCommand, ProcessDataOut,
    TactileSample, TaskGoal,
};
use touchplan_planner::active_goal::Offer;
use touchplan_planner::goal::GoalLimits;
use touchplan_planner::stage::{PlannerInputs, PlannerOutputs, PlannerStage};
use touchplan_planner::{JointVector, Planner, PlannerConfig};
use touchplan_runtime::cycle::{CycleStep, CycleTime, Stamp};
use touchplan_sim::{Sim, SimConfig};
use touchplan_tactile::Module;
use touchplan_tactile::stage::{TactileInputs, TactileOutputs, TactileStage, raw_frame};

/// The repository root (configuration paths are relative to it, as for the stages).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// The experiment's directory.
fn experiment_dir() -> PathBuf {
    root().join("config/experiments/elastic_band")
}

/// `goal.toml`: the end-effector line, published as a TaskGoal `start_after_s` after Running.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Goal {
    waypoints: Vec<[f64; 3]>,
    durations: Vec<f64>,
    start_after_s: f64,
}

impl Goal {
    fn load(path: &Path) -> Goal {
        let text = std::fs::read_to_string(path).expect("goal.toml");
        toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
    }
}

/// Everything one run needs.
#[derive(Clone)]
struct Experiment {
    sim: SimConfig,
    ethercat: EthercatConfig,
    tactile: Module,
    filter: ContactFilterConfig,
    planner: PlannerConfig,
    goal: Goal,
    /// Simulated time (s) from the first cycle.
    duration_s: f64,
}

impl Experiment {
    /// The committed experiment with the planner configuration `planner` (file name in the
    /// experiment directory), the other stages' files as in config/launch/sim.toml.
    fn load(planner: &str) -> Experiment {
        let root = root();
        let dir = experiment_dir();
        // EthercatConfig resolves its paths against the current directory, like the stage.
        std::env::set_current_dir(&root).expect("cd to the repository root");
        let sim = SimConfig::load_with_base(dir.join("sim.toml"), &root).expect("sim.toml");
        let ethercat = EthercatConfig::load(root.join("config/ethercat/sim.toml")).expect("ecat");
        let tactile = Module::load(&root.join("config/tactile/link4.toml")).expect("tactile");
        let filter = ContactFilterConfig::from_toml_file(root.join("config/filter/default.toml"))
            .expect("filter");
        let planner = PlannerConfig::load(&dir.join(planner)).expect("planner config");
        Experiment {
            sim,
            ethercat,
            tactile,
            filter,
            planner,
            goal: Goal::load(&dir.join("goal.toml")),
            duration_s: 12.0,
        }
    }
}

/// One cycle's record.
#[derive(Clone, Copy, Debug, Default)]
struct Sample {
    t: f64,
    /// |F_sen| the tactile module estimated (newest reading, world frame), N.
    f_tactile: f64,
    /// |F_sen| after the filter stage's low-pass (what the planner sees before eq. (35)), N.
    f_filtered: f64,
    /// The sim's true band force, N.
    f_true: f64,
    /// Band deflection, m.
    deflection: f64,
    /// Measured q_dot^T q_dot (joint state), Fig. 7.
    qdot_sq: f64,
    /// Distance of the true tip from the commanded line segment, m.
    line_dev: f64,
    /// |w_d - w| of the planner, m.
    task_error: f64,
    /// The nullspace limiter scaled the command.
    limiter: bool,
    /// k_n of eq. (25).
    k_n: f64,
    /// Centre of link 4 (the module frame), world, m.
    c4: Vector3<f64>,
    /// Link 4's axis (module x), world.
    axis4: Vector3<f64>,
}

/// The whole run.
struct Run {
    samples: Vec<Sample>,
    goal_t: f64,
    line: (Vector3<f64>, Vector3<f64>),
    start_tip: Vector3<f64>,
    first_state_tip: Vector3<f64>,
    /// Largest change of a commanded joint velocity in one cycle, from the start until 0.5 s
    /// after the goal (before any contact), rad/s.
    max_jump: f64,
}

fn distance_to_segment(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let d = b - a;
    let s = ((p - a).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
    (p - (a + d * s)).norm()
}

/// The goal as a client sends it on `planner/goal`.
fn task_goal(goal: &Goal) -> TaskGoal {
    let mut g = TaskGoal {
        goal_id: 1,
        count: goal.waypoints.len() as u32,
        ..Default::default()
    };
    g.waypoints[..goal.waypoints.len()].copy_from_slice(&goal.waypoints);
    g.durations[..goal.durations.len()].copy_from_slice(&goal.durations);
    g
}

/// Runs the experiment in one process: see the module docs.
fn run(exp: &Experiment) -> Run {
    const DT_NS: u64 = 1_000_000;
    let mut sim = Sim::new(&exp.sim, exp.sim.file.seed).expect("sim");
    let limits = exp.ethercat.joint_limits().expect("limits");
    let mut cycle = Cycle::new(&CycleConfig::from_config(&exp.ethercat, &limits)).expect("cycle");
    let n = cycle.len();
    let chain = exp.sim.chain.clone();
    let tip = chain.tip();
    let link4 = chain
        .link(&exp.tactile.config().frame)
        .expect("module frame");
    // the binaries' defaults: --joint-state-max-age-ms 20, --stale-ms 12
    let mut tactile = TactileStage::new(&exp.tactile, 0, chain.clone(), link4, 20_000_000, 0);
    let mut filter = ContactStage::new(&exp.filter, 1, 12_000_000).expect("filter");
    let limits = GoalLimits::of(&chain, &exp.planner);
    let planner = Planner::new(chain.clone(), &exp.planner).expect("planner");
    let mut planner = PlannerStage::new(planner, limits, &exp.planner);
    // the publishers' stamps: tactile samples, joint states, commands, the goal
    let mut stamps = [Stamp::new(); 4];
    let mut tactile_in = TactileInputs::default();
    let mut tactile_out = TactileOutputs::default();
    let mut filter_in = FilterInputs::default();
    let mut filter_out = FilterOutputs::default();
    let mut planner_in = PlannerInputs::default();
    let mut planner_out = PlannerOutputs::default();

    let line = (
        Vector3::from(*exp.goal.waypoints.first().expect("a waypoint")),
        Vector3::from(*exp.goal.waypoints.last().expect("a waypoint")),
    );
    let start_tip = chain
        .forward(sim.joint_positions())
        .point(&tip, &Vector3::zeros());

    let mut outputs = [touchplan_drive::AxisOutputs::default(); MAX_JOINTS];
    let mut command: Option<JointCommand> = None;
    let mut last_js: Option<JointState> = None;
    let mut newest_sample: Option<TactileSample> = None;
    let mut running_at: Option<f64> = None;
    let mut goal_sent = false;
    let mut goal_t = f64::NAN;
    let mut first_state_tip = Vector3::zeros();
    let mut last_qdot = JointVector::zeros();
    let mut max_jump = 0.0f64;
    let steps = (exp.duration_s * 1000.0) as u64;
    let mut samples = Vec::with_capacity(steps as usize);
    for k in 1..=steps {
        let now = k * DT_NS;
        let tick = CycleTime::of_cycle(k, DT_NS);
        let t = k as f64 * 1e-3;
        // supervisor: the dead-man refresh of the relay (every 10 ms, 50 ms timeout)
        if k % 10 == 1 {
            let mut p = PowerCommand {
                energize: 1,
                timeout_ns: 50_000_000,
                ..Default::default()
            };
            p.header.t_produced_ns = now;
            sim.power_command(&p, now);
        }
        // ethercat tick k: the command of cycle k-1
        cycle.prepare(k, command.as_ref(), &mut outputs);
        let mut out = ProcessDataOut {
            count: n as u32,
            ..Default::default()
        };
        out.header.cycle = k;
        out.header.t_cycle_ns = now;
        for (d, o) in out.drives[..n].iter_mut().zip(&outputs[..n]) {
            *d = DriveOutputs::from(*o);
        }
        let (answer, burst) = sim.step(&out, now);
        // the tactile stage reads the frames with the newest joint state it has (cycle k-1),
        // from the first one on (as touchplan_experiment::lockstep::run: a reading before it
        // is published ORIENTATION_STALE, without gravity compensation, and the filter takes
        // no force from it)
        tactile_in.joint_state = last_js;
        let frames = if last_js.is_some() {
            burst.frames()
        } else {
            &[]
        };
        for f in frames {
            tactile_in.frame = Some(raw_frame(f));
            tactile.step(tick, &tactile_in, &mut tactile_out);
            if let Some(mut s) = tactile_out.sample {
                stamps[0].stamp(&mut s, tick);
                newest_sample = Some(s);
            }
        }
        // and looks at its data's age once a wake
        tactile_in.frame = None;
        tactile.step(tick, &tactile_in, &mut tactile_out);
        if let Some(mut s) = tactile_out.stale {
            stamps[0].stamp(&mut s, tick);
            newest_sample = Some(s);
        }
        let mut inputs = [touchplan_drive::AxisInputs::default(); MAX_JOINTS];
        for (i, d) in inputs[..n].iter_mut().zip(&answer.drives[..n]) {
            *i = touchplan_drive::AxisInputs::from(*d);
        }
        let status = ExchangeStatus {
            working_counter_ok: true,
            powered: answer.flags & touchplan_ipc::ProcessDataIn::POWERED != 0,
        };
        let mut js = cycle.finish(k, now, &inputs[..n], status);
        stamps[1].stamp(&mut js, tick);
        last_js = Some(js);
        // filter stage, woken by cycle k
        filter_in.joint_state = js;
        filter_in.samples[0] = newest_sample;
        filter.step(tick, &filter_in, &mut filter_out);
        let cf = filter_out.contact_force;
        // planner stage, woken by the contact force of cycle k
        planner_in.joint_state = js;
        planner_in.contacts = Some(cf);
        planner.step(tick, &planner_in, &mut planner_out);
        if let (Some(mut cmd), Some(o)) = (planner_out.command, planner_out.planner) {
            stamps[2].stamp(&mut cmd, tick);
            // the start and the goal must not jump (drift compensation, replanning)
            if !goal_sent || t < goal_t + 0.5 {
                max_jump = max_jump.max((o.q_dot - last_qdot).amax());
            }
            last_qdot = o.q_dot;
            command = Some(cmd);
            if running_at.is_none() && js.flags & JointState::ENABLED != 0 {
                running_at = Some(t);
                first_state_tip = o.w;
            }
            if let Some(r) = running_at
                && !goal_sent
                && t >= r + exp.goal.start_after_s
            {
                let mut g = task_goal(&exp.goal);
                stamps[3].stamp(&mut g, tick);
                let offer = planner.offer(&g);
                assert!(matches!(offer, Offer::Accepted(_)), "goal: {offer:?}");
                let _ = planner.take_goal_change();
                goal_sent = true;
                goal_t = t;
            }
            let band = sim.band_contact();
            let q_true = sim.joint_positions();
            let frames = chain.forward(q_true);
            let w_true = frames.point(&tip, &Vector3::zeros());
            let pose4 = frames.isometry(&link4);
            let mut qdot_sq = 0.0;
            for i in 0..n {
                qdot_sq += js.velocity[i] * js.velocity[i];
            }
            let c = &o.status.contacts[0];
            samples.push(Sample {
                t,
                f_tactile: newest_sample.map_or(0.0, |s| Vector3::from(s.force_world).norm()),
                f_filtered: Vector3::from(cf.contacts[0].force_sen).norm(),
                f_true: band.force_world.norm(),
                deflection: band.deflection,
                qdot_sq,
                line_dev: distance_to_segment(&w_true, &line.0, &line.1),
                task_error: o.status.task_error,
                limiter: o.status.limiter_active,
                k_n: c.k_n,
                c4: pose4.translation.vector,
                axis4: pose4.rotation * Vector3::x(),
            });
        }
    }
    Run {
        samples,
        goal_t,
        line,
        start_tip,
        first_state_tip,
        max_jump,
    }
}

/// The numbers of one run (forces in N, times in s, from the goal on).
#[derive(Clone, Copy, Debug)]
struct Findings {
    /// Peak |F_sen| estimated by the tactile module (the pipeline's raw measurement).
    peak_tactile: f64,
    /// Peak after the filter stage's low-pass (what the planner sees before eq. (35)).
    peak_filtered: f64,
    /// Peak of the sim's true band force.
    peak_true: f64,
    /// First contact: the filtered force first above F_th, s after the goal.
    t_contact: f64,
    /// From first contact until the filtered force is back under F_th (NaN: never).
    t_relief: f64,
    /// Filtered force 1 s after first contact.
    f_1s: f64,
    /// Mean filtered force from first contact to the end of the run.
    f_mean: f64,
    /// Filtered and true force at the end of the run (line done, settled).
    end_filtered: f64,
    end_true: f64,
    /// Peak measured q_dot^T q_dot (Fig. 7), rad^2/s^2 (+ m^2/s^2 of the lift).
    peak_qdot_sq: f64,
    /// Max distance of the true tip from the line segment w0 -> w1, m.
    max_line_dev: f64,
    /// Share of cycles with the nullspace limiter active.
    limiter_frac: f64,
}

fn analyse(run: &Run, f_th: f64) -> Findings {
    let s = &run.samples;
    let g = run.goal_t;
    let after = |t0: f64| s.iter().filter(move |x| x.t >= t0);
    let peak = |f: fn(&Sample) -> f64| after(g).map(f).fold(0.0, f64::max);
    let first = after(g).find(|x| x.f_filtered > f_th).map(|x| x.t);
    let (t_contact, t_relief, f_1s, f_mean) = match first {
        Some(tc) => {
            let relief = after(tc)
                .find(|x| x.f_filtered < f_th)
                .map_or(f64::NAN, |x| x.t - tc);
            let f_1s = after(tc + 1.0).next().map_or(f64::NAN, |x| x.f_filtered);
            let (sum, n) = after(tc).fold((0.0, 0usize), |(a, n), x| (a + x.f_filtered, n + 1));
            (tc - g, relief, f_1s, sum / n.max(1) as f64)
        }
        None => (f64::NAN, f64::NAN, f64::NAN, 0.0),
    };
    let end = s.last().copied().unwrap_or_default();
    let n = after(g).count().max(1) as f64;
    Findings {
        peak_tactile: peak(|x| x.f_tactile),
        peak_filtered: peak(|x| x.f_filtered),
        peak_true: peak(|x| x.f_true),
        t_contact,
        t_relief,
        f_1s,
        f_mean,
        end_filtered: end.f_filtered,
        end_true: end.f_true,
        peak_qdot_sq: peak(|x| x.qdot_sq),
        max_line_dev: peak(|x| x.line_dev),
        limiter_frac: after(g).filter(|x| x.limiter).count() as f64 / n,
    }
}

fn print_header() {
    println!(
        "{:<9} {:>7} {:>7} {:>7} {:>6} {:>7} {:>6} {:>6} {:>7} {:>7} {:>7} {:>7} {:>6}",
        "ctrl",
        "Fpk_tac",
        "Fpk_flt",
        "Fpk_tru",
        "t_con",
        "t_relf",
        "F_1s",
        "F_mean",
        "Fend_f",
        "Fend_tr",
        "qd2_pk",
        "dev_mm",
        "limit"
    );
}

fn print_row(name: &str, f: &Findings) {
    println!(
        "{name:<9} {:>7.2} {:>7.2} {:>7.2} {:>6.2} {:>7.2} {:>6.2} {:>6.2} {:>7.2} {:>7.2} {:>7.3} {:>7.3} {:>6.3}",
        f.peak_tactile,
        f.peak_filtered,
        f.peak_true,
        f.t_contact,
        f.t_relief,
        f.f_1s,
        f.f_mean,
        f.end_filtered,
        f.end_true,
        f.peak_qdot_sq,
        f.max_line_dev * 1e3,
        f.limiter_frac,
    );
}

/// Prints a coarse trace of one run (every 0.25 s).
fn print_trace(r: &Run) {
    for s in r.samples.iter().step_by(250) {
        println!(
            "  t {:5.2} F_tac {:6.2} F_flt {:6.2} F_true {:6.2} defl {:6.3} qd2 {:6.3} dev {:7.4} e {:7.4} k_n {:7.4} lim {}",
            s.t,
            s.f_tactile,
            s.f_filtered,
            s.f_true,
            s.deflection,
            s.qdot_sq,
            s.line_dev,
            s.task_error,
            s.k_n,
            s.limiter
        );
    }
}

/// The tolerances of the paper's findings (Sec. V, Figs. 6 and 7) on this stand-in.
fn findings_hold(base: &Findings, grad: &Findings, fb: &Findings) -> Vec<String> {
    let mut bad = Vec::new();
    let mut check = |ok: bool, what: String| {
        if !ok {
            bad.push(what);
        }
    };
    // "it tensions the band increasing the resulting force to > 20 N"
    check(
        base.peak_tactile > 20.0 && base.peak_true > 20.0,
        format!(
            "baseline peak {:.2} N (tactile), {:.2} N (true): not > 20 N",
            base.peak_tactile, base.peak_true
        ),
    );
    // "the external force can be reduced to < 15 N by suitable nullspace motion"
    for (name, f) in [("gradient", grad), ("feedback", fb)] {
        check(
            f.peak_tactile < 15.0 && f.peak_true < 15.0,
            format!(
                "{name} peak {:.2} N (tactile), {:.2} N (true): not < 15 N",
                f.peak_tactile, f.peak_true
            ),
        );
    }
    // "the feedback controller manages to decrease the external force faster": after the
    // same first contact it is back under F_th while the gradient's is not, it is lower 1 s
    // after contact, and lower on average over the contact.
    check(
        (fb.t_contact - grad.t_contact).abs() < 0.05,
        format!(
            "first contact differs: gradient {:.3} s, feedback {:.3} s",
            grad.t_contact, fb.t_contact
        ),
    );
    check(
        fb.t_relief.is_finite() && (grad.t_relief.is_nan() || grad.t_relief > fb.t_relief),
        format!(
            "relief: feedback {:.2} s, gradient {:.2} s",
            fb.t_relief, grad.t_relief
        ),
    );
    check(
        fb.f_1s < 0.5 * grad.f_1s,
        format!(
            "1 s after contact: feedback {:.2} N, gradient {:.2} N",
            fb.f_1s, grad.f_1s
        ),
    );
    check(
        fb.f_mean < 0.8 * grad.f_mean,
        format!(
            "mean contact force: feedback {:.2} N, gradient {:.2} N",
            fb.f_mean, grad.f_mean
        ),
    );
    // "... resulting in higher joint velocities" (Fig. 7)
    check(
        fb.peak_qdot_sq > 2.0 * grad.peak_qdot_sq,
        format!(
            "peak qdot^2: feedback {:.3}, gradient {:.3}",
            fb.peak_qdot_sq, grad.peak_qdot_sq
        ),
    );
    // "both ... are not able to completely eliminate the contact force"
    for (name, f) in [("gradient", grad), ("feedback", fb)] {
        check(
            f.end_filtered > 2.0 * 2.0 && f.end_true > 4.0,
            format!(
                "{name} ends at {:.2} N (filtered), {:.2} N (true): contact removed",
                f.end_filtered, f.end_true
            ),
        );
    }
    // the end effector stays on its line with the nullspace controllers
    for (name, f) in [("baseline", base), ("gradient", grad), ("feedback", fb)] {
        check(
            f.max_line_dev < 5e-3,
            format!("{name}: tip {:.2} mm off the line", f.max_line_dev * 1e3),
        );
    }
    bad
}

/// The paper's Sec. V on the in-process loop: see the module docs.
#[test]
fn elastic_band_findings() {
    let started = std::time::Instant::now();
    let mut results = Vec::new();
    println!("elastic band, in-process loop (12 s simulated per controller)");
    print_header();
    for (name, file) in [
        ("baseline", "baseline.toml"),
        ("gradient", "gradient.toml"),
        ("feedback", "feedback.toml"),
    ] {
        let exp = Experiment::load(file);
        let f_th = exp.filter.threshold_n;
        let r = run(&exp);
        // the line starts at the tip at q0, and the planner's start does not jump
        let w0 = r.line.0;
        assert!(
            (r.start_tip - w0).norm() < 1e-3,
            "goal.toml's first waypoint {w0:?} is not the tip at initial_q {:?}",
            r.start_tip
        );
        assert!((r.first_state_tip - w0).norm() < 1e-3);
        assert!(
            r.max_jump < 0.05,
            "{name}: command jumped by {} rad/s",
            r.max_jump
        );
        let f = analyse(&r, f_th);
        print_row(name, &f);
        if std::env::var("BAND_TRACE").is_ok() {
            print_trace(&r);
        }
        results.push(f);
    }
    println!(
        "(t_con: first |F| > F_th after the goal; t_relf: from it until |F| < F_th again; F_1s: 1 s \
         after it; forces filtered unless _tac/_tru; dev: tip from the line) in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    let bad = findings_hold(&results[0], &results[1], &results[2]);
    assert!(
        bad.is_empty(),
        "findings of Sec. V not reproduced:\n{}",
        bad.join("\n")
    );
}

fn env_list(name: &str) -> Option<Vec<f64>> {
    std::env::var(name).ok().map(|v| {
        v.split(',')
            .map(|x| x.trim().parse::<f64>().expect("number"))
            .collect()
    })
}

/// Scene exploration (not a check): `BAND_Q0`, `BAND_POS` (x,y), `BAND_W1` (x,y,z),
/// `BAND_DUR` (s), `BAND_T` (run length) override the committed experiment; prints the table.
#[test]
#[ignore = "exploration tool: BAND_* environment variables"]
fn explore() {
    print_header();
    for (name, file) in [
        ("baseline", "baseline.toml"),
        ("gradient", "gradient.toml"),
        ("feedback", "feedback.toml"),
    ] {
        let mut exp = Experiment::load(file);
        if let Some(q) = env_list("BAND_Q0") {
            exp.sim.file.initial_q = Some(q);
        }
        if let Some(b) = env_list("BAND_POS") {
            exp.sim.scene.band.position = [b[0], b[1]];
        }
        if let Some(a) = env_list("BAND_ALPHA") {
            exp.planner.rmrc.alpha = a[0];
        }
        if let Some(t) = env_list("BAND_T") {
            exp.duration_s = t[0];
        }
        let sim = Sim::new(&exp.sim, 0).expect("sim");
        let chain = &exp.sim.chain;
        let w0 = chain
            .forward(sim.joint_positions())
            .point(&chain.tip(), &Vector3::zeros());
        let mut w1 = Vector3::from(*exp.goal.waypoints.last().expect("wp"));
        if let Some(w) = env_list("BAND_W1") {
            w1 = Vector3::new(w[0], w[1], w[2]);
        }
        if let Some(w) = env_list("BAND_DW") {
            w1 = w0 + Vector3::new(w[0], w[1], w[2]);
        }
        let mut dur = *exp.goal.durations.last().expect("dur");
        if let Some(d) = env_list("BAND_DUR") {
            dur = d[0];
        }
        exp.goal.waypoints = vec![w0.into(), w1.into()];
        exp.goal.durations = vec![0.2, dur];
        if let Some(frac) = env_list("BAND_AUTO") {
            // place the band where link 4 is at `frac` of the line, just ahead of its motion
            let mut dry = exp.clone();
            dry.sim.scene.band.enabled = false;
            let r = run(&dry);
            let tc = r.goal_t + 0.2 + frac[0] * dur;
            let i = r.samples.iter().position(|x| x.t >= tc).expect("t");
            let (a, b) = (&r.samples[i], &r.samples[i + 10]);
            let v = b.c4 - a.c4;
            let mut ax = a.axis4;
            ax.z = 0.0;
            let ax = ax.normalize();
            let mut nrm = Vector3::new(v.x, v.y, 0.0);
            nrm -= ax * nrm.dot(&ax);
            let nrm = nrm.normalize();
            let pos = a.c4 + nrm * exp.sim.scene.cover.radius_m;
            exp.sim.scene.band.position = [pos.x, pos.y];
            if name == "baseline" {
                println!(
                    "band at {:.4},{:.4} n {:.3},{:.3} c4 {:.3?}",
                    pos.x, pos.y, nrm.x, nrm.y, a.c4
                );
            }
        }
        if name == "baseline" {
            println!("w0 = {w0:?}");
        }
        let r = run(&exp);
        let f = analyse(&r, 2.0);
        print_row(name, &f);
        if std::env::var("BAND_TRACE").is_ok() {
            print_trace(&r);
        }
    }
}

/// The real pipeline (`touchplan up` with config/launch/sim.toml, whose sim and planner
/// `--config` are replaced by the experiment's files) against the in-process loop: prints both
/// rows. Needs the stage binaries (built on first use); takes ~25 s. `BAND_CTRL` = baseline |
/// gradient | feedback (default feedback).
#[test]
#[ignore = "launches the whole pipeline for ~20 s; run by hand"]
fn pipeline_follows_the_loop() {
    use std::time::{Duration, Instant};
    use touchplan_ipc::{TaskGoal, topics};
    let ctrl = std::env::var("BAND_CTRL").unwrap_or_else(|_| "feedback".into());
    let planner_file = format!("{ctrl}.toml");
    let exp = Experiment::load(&planner_file);
    let mut sb = touchplan_tests::Sandbox::new("band");
    let launch = touchplan_tests::shipped_launch("config/launch/sim.toml");
    let launch = launch
        .replace(
            "\"config/sim/default.toml\"",
            "\"config/experiments/elastic_band/sim.toml\"",
        )
        .replace(
            "\"config/planner/default.toml\"",
            &format!("\"config/experiments/elastic_band/{planner_file}\""),
        );
    let launch_path = sb.dir.join("launch.toml");
    std::fs::write(&launch_path, launch).expect("write launch");
    let mut up = sb.command("touchplan");
    up.args(["up", &launch_path.to_string_lossy(), "--duration", "40"]);
    sb.spawn("supervisor", up);
    let node = sb.node("band-test");
    let ns = sb.namespace.clone();
    let stages = ["sim", "ethercat", "tactile", "filter", "planner"];
    touchplan_runtime::testing::wait_for_running(&node, &ns, &stages, Duration::from_secs(60))
        .expect("every stage Running");
    let tactile = topics::TACTILE
        .subscriber(&node, &ns, 1024)
        .expect("tactile");
    let contacts = topics::CONTACT_FORCE
        .subscriber(&node, &ns, 4096)
        .expect("cf");
    let joints = topics::JOINT_STATE
        .subscriber(&node, &ns, 4096)
        .expect("js");
    let status = topics::PLANNER_STATUS
        .subscriber(&node, &ns, 4096)
        .expect("st");
    let mut goals = topics::TASK_GOAL.publisher(&node, &ns).expect("goal");
    let t0 = Instant::now();
    let mut goal_cycle = None;
    let mut f_tac = 0.0;
    let mut by_cycle: std::collections::BTreeMap<u64, Sample> = Default::default();
    let mut misses = 0u64;
    let (a, b) = (
        Vector3::from(exp.goal.waypoints[0]),
        Vector3::from(*exp.goal.waypoints.last().expect("wp")),
    );
    while t0.elapsed() < Duration::from_secs_f64(exp.goal.start_after_s + 11.0) {
        if goal_cycle.is_none() && t0.elapsed() >= Duration::from_secs_f64(exp.goal.start_after_s) {
            let mut g = TaskGoal {
                goal_id: 1,
                count: exp.goal.waypoints.len() as u32,
                ..Default::default()
            };
            for (i, (w, d)) in exp
                .goal
                .waypoints
                .iter()
                .zip(&exp.goal.durations)
                .enumerate()
            {
                g.waypoints[i] = *w;
                g.durations[i] = *d;
            }
            goals.send(g).expect("send goal");
            goal_cycle = Some(joints.latest().expect("rx").map_or(0, |j| j.header.cycle));
        }
        while let Some(s) = tactile.next().expect("rx") {
            f_tac = Vector3::from(s.force_world).norm();
        }
        while let Some(c) = contacts.next().expect("rx") {
            let e = by_cycle.entry(c.header.cycle).or_default();
            e.f_filtered = Vector3::from(c.contacts[0].force_sen).norm();
            e.f_tactile = f_tac;
        }
        while let Some(j) = joints.next().expect("rx") {
            let e = by_cycle.entry(j.header.cycle).or_default();
            e.t = j.header.cycle as f64 * 1e-3;
            e.qdot_sq = (0..j.count as usize)
                .map(|i| j.velocity[i] * j.velocity[i])
                .sum();
            misses = j.deadline_misses;
        }
        while let Some(s) = status.next().expect("rx") {
            let e = by_cycle.entry(s.header.cycle).or_default();
            e.line_dev = distance_to_segment(&Vector3::from(s.w), &a, &b);
            e.task_error = s.task_error;
            e.k_n = s.k_n[0];
            e.limiter = s.flags & touchplan_ipc::PlannerStatus::LIMITER_ACTIVE != 0;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let samples: Vec<Sample> = by_cycle.into_values().filter(|s| s.t > 0.0).collect();
    let goal_t = goal_cycle.expect("goal sent") as f64 * 1e-3;
    let first_tip = samples.first().map(|s| s.t).unwrap_or(0.0);
    let pipe = Run {
        samples,
        goal_t,
        line: (a, b),
        start_tip: a,
        first_state_tip: a,
        max_jump: 0.0,
    };
    let f_pipe = analyse(&pipe, exp.filter.threshold_n);
    let f_loop = analyse(&run(&exp), exp.filter.threshold_n);
    println!(
        "{ctrl}: pipeline ({} samples from cycle {first_tip:.3} s, {misses} deadline misses) vs in-process loop (true force column: n/a in the pipeline)",
        pipe.samples.len()
    );
    print_header();
    print_row("pipeline", &f_pipe);
    print_row("loop", &f_loop);
    if std::env::var("BAND_TRACE").is_ok() {
        print_trace(&pipe);
    }
    assert!(f_pipe.peak_qdot_sq > 0.0, "the arm did not move");
}
