//! `Planner::step` against its own recorded past: reference outputs written by the 16-wide
//! formulation the planner had before it computed on the chain's own dof (issue 20), committed
//! in `tests/oracle/step_reference.json`. The present step must reproduce them to floating-point
//! rounding: every number within `1e-12 * max(|reference|, 1)` (relative above 1, absolute
//! below), the same fault, the same contact phases.
//!
//! The scenarios drive every controller kind through random inputs (a random walk of `q` within
//! the limits, random `q_dot`, contacts switching between fresh, stale and absent with random
//! forces, one slot with the sensor's contact point), with joint weights, collision costs, the
//! barrier joint-limit cost, the online stiffness in the gains, and a damping band wide enough
//! that the damped pseudoinverse is in use. Each scenario runs 300 steps; every 10th output is
//! compared (the state between them carries the rest).
//!
//! To re-record (only when a change of the results is intended and understood):
//! `TOUCHPLAN_WRITE_STEP_REFERENCE=1 cargo test -p touchplan-planner --test step_reference`.
#![allow(clippy::unwrap_used)]

mod common;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use touchplan_kinematics::JointVector;
use touchplan_planner::{ContactState, Planner, PlannerConfig, PlannerOutput};

const STEPS: usize = 300;
const EVERY: usize = 10;
const TOL: f64 = 1e-12;
const FILE: &str = "tests/oracle/step_reference.json";

/// A reproducible generator (the recorded file depends on it: do not change it).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

#[derive(Serialize, Deserialize, Debug, PartialEq)]
struct Record {
    step: usize,
    fault: Option<String>,
    phases: Vec<String>,
    /// q_dot, q_cmd (dof each), w_d, w, then the status scalars (see `numbers`).
    values: Vec<Option<f64>>,
}

#[derive(Serialize, Deserialize)]
struct Scenario {
    name: String,
    records: Vec<Record>,
}

fn opt(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn record(step: usize, dof: usize, out: &PlannerOutput) -> Record {
    let s = &out.status;
    let mut values = Vec::new();
    values.extend((0..dof).map(|i| opt(out.q_dot[i])));
    values.extend((0..dof).map(|i| opt(out.q_cmd[i])));
    values.extend(out.w_d.iter().chain(out.w.iter()).map(|x| opt(*x)));
    for x in [
        s.task_error,
        s.limiter_scale,
        s.velocity_scale,
        s.relax_scale,
        s.manipulability,
        s.damping,
    ] {
        values.push(opt(x));
    }
    for c in &s.contacts[..2] {
        for x in [
            c.force,
            c.x_dot_d_eff,
            c.k_n,
            c.k_t,
            c.k_j,
            c.u_n,
            c.u_t,
            c.u_j,
            c.f_int,
            c.t_t,
            c.nullspace_authority,
            c.stiffness.unwrap_or(f64::NAN),
            c.stiffness_used,
        ] {
            values.push(opt(x));
        }
    }
    Record {
        step,
        fault: s.fault.map(|f| format!("{f:?}")),
        phases: s.contacts[..2]
            .iter()
            .map(|c| format!("{:?}/{:?}", c.state, c.phase))
            .collect(),
        values,
    }
}

/// The scenarios: (name, controller, extra TOML).
fn scenarios() -> Vec<(String, String)> {
    let contacts = "[[contacts]]\nlink = \"tactile_link4\"\npoint = [0.0, 0.0, 0.0]\n\
                    [[contacts]]\nlink = \"tactile_link6\"\npoint = [0.01, 0.0, 0.02]\n\
                    point_from_sensor = true\n";
    let weights = "[rmrc.weights]\njoint1 = 4.0\njoint3 = 0.5\njoint8 = 2.0\n";
    let collision = "[[costs.bodies]]\nlink = \"link4\"\na = [0.0, 0.0, 0.0]\nb = [0.35, 0.0, 0.0]\n\
                     radius = 0.05\n[[scene.spheres]]\ncenter = [0.3, 0.5, 1.1]\nradius = 0.3\n";
    let damped = "[rmrc]\ndamping_threshold = 0.6\ndamping_max = 0.3\n";
    let mut out = Vec::new();
    for kind in [
        "baseline",
        "gradient",
        "nullspace",
        "taskspace",
        "jointspace",
        "combined",
    ] {
        out.push((
            kind.to_string(),
            format!("controller = \"{kind}\"\n{contacts}"),
        ));
        out.push((
            format!("{kind}+weights+collision+gains"),
            format!(
                "controller = \"{kind}\"\n{contacts}{weights}{collision}\
                 [stiffness]\nuse_for_gains = true\n[costs]\njoint_limit = \"barrier\"\n"
            ),
        ));
    }
    out.push((
        "nullspace+damped".into(),
        format!("controller = \"nullspace\"\n{contacts}{damped}"),
    ));
    out.push((
        "combined+damped+weights".into(),
        format!("controller = \"combined\"\n{contacts}{damped}{weights}"),
    ));
    out
}

fn run(name: &str, toml: &str, seed: u64) -> Scenario {
    let chain = common::chain();
    let dof = chain.dof();
    let cfg = PlannerConfig::from_toml_str(toml, name).unwrap();
    let (lo, hi) = (*chain.lower_limits(), *chain.upper_limits());
    let mut planner = Planner::new(chain, &cfg).unwrap();
    let mut rng = Lcg(seed);
    let mut q = common::q_test();
    planner.start_from(&q, &JointVector::zeros());
    let w0 = planner.desired().position;
    planner
        .set_goal(w0 + Vector3::new(-0.1, 0.15, -0.05))
        .unwrap();
    let mut input = planner.input_template();
    let mut states = [ContactState::Absent; 2];
    let mut forces = [Vector3::zeros(); 2];
    let mut records = Vec::new();
    for step in 0..STEPS {
        for i in 0..dof {
            let margin = 0.05 * (hi[i] - lo[i]);
            q[i] = (q[i] + rng.uniform(-0.01, 0.01)).clamp(lo[i] + margin, hi[i] - margin);
        }
        input.q = q;
        input.q_dot = JointVector::from_fn(|i, _| {
            if i < dof {
                rng.uniform(-0.05, 0.05)
            } else {
                0.0
            }
        });
        for k in 0..2 {
            // a contact lasts ~30 steps, a gap ~15, stale samples now and then
            let u = rng.next();
            states[k] = match states[k] {
                ContactState::Fresh if u < 0.03 => ContactState::Absent,
                ContactState::Fresh if u < 0.06 => ContactState::Stale,
                ContactState::Stale if u < 0.5 => ContactState::Fresh,
                ContactState::Absent if u < 0.07 => {
                    forces[k] = Vector3::new(
                        rng.uniform(-1.0, 1.0),
                        rng.uniform(-1.0, 1.0),
                        rng.uniform(-1.0, 1.0),
                    );
                    ContactState::Fresh
                }
                s => s,
            };
            // the force grows and shrinks during a contact, through zero at times
            forces[k] += Vector3::new(
                rng.uniform(-0.3, 0.3),
                rng.uniform(-0.3, 0.3),
                rng.uniform(-0.3, 0.4),
            );
            let c = &mut input.contacts[k];
            c.state = states[k];
            c.force = touchplan_filter::threshold(forces[k] * 4.0, 2.0);
            c.sensor_point = Some(Vector3::new(
                rng.uniform(-0.02, 0.02),
                rng.uniform(-0.02, 0.02),
                rng.uniform(0.0, 0.05),
            ));
        }
        let out = planner.step(&input);
        if step % EVERY == EVERY - 1 {
            records.push(record(step, dof, &out));
        }
    }
    Scenario {
        name: name.to_owned(),
        records,
    }
}

fn all() -> Vec<Scenario> {
    scenarios()
        .iter()
        .enumerate()
        .map(|(k, (name, toml))| run(name, toml, 1000 + k as u64))
        .collect()
}

#[test]
fn step_matches_the_recorded_16_wide_formulation() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(FILE);
    let now = all();
    if std::env::var_os("TOUCHPLAN_WRITE_STEP_REFERENCE").is_some() {
        let json = serde_json::to_string(&now).unwrap();
        std::fs::write(&path, json + "\n").unwrap();
        return;
    }
    let reference: Vec<Scenario> =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(reference.len(), now.len());
    let (mut worst, mut compared, mut damped, mut contacts) = (0.0f64, 0usize, 0usize, 0usize);
    for (r, n) in reference.iter().zip(&now) {
        assert_eq!(r.name, n.name);
        assert_eq!(r.records.len(), n.records.len(), "{}", r.name);
        for (a, b) in r.records.iter().zip(&n.records) {
            let at = format!("{} step {}", r.name, a.step);
            assert_eq!(a.step, b.step, "{at}");
            assert_eq!(a.fault, b.fault, "{at}: fault");
            assert_eq!(a.phases, b.phases, "{at}: contact phases");
            assert_eq!(a.values.len(), b.values.len(), "{at}");
            for (k, (x, y)) in a.values.iter().zip(&b.values).enumerate() {
                match (x, y) {
                    (Some(x), Some(y)) => {
                        let err = (x - y).abs() / x.abs().max(1.0);
                        worst = worst.max(err);
                        assert!(err <= TOL, "{at}: value {k}: {y} vs reference {x}");
                        compared += 1;
                    }
                    (None, None) => {}
                    _ => panic!("{at}: value {k}: {y:?} vs reference {x:?}"),
                }
            }
            // the status scalar `damping` (after q_dot, q_cmd, w_d, w and 5 scalars)
            let dof = (a.values.len() - 6 - 6 - 26) / 2;
            if a.values[2 * dof + 6 + 5].is_some_and(|d| d > 0.0) {
                damped += 1;
            }
            contacts += usize::from(a.phases.iter().any(|p| p.contains("Contact")));
        }
    }
    // the scenarios reach what they are meant to reach
    assert!(compared > 10_000, "{compared} numbers compared");
    assert!(damped >= 40, "{damped} records with damping");
    assert!(contacts >= 100, "{contacts} records in contact");
    println!("{compared} numbers, largest scaled difference {worst:e}");
}
