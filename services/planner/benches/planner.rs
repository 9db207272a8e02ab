//! One full planner step on the 9-DOF default model (FK, tip and contact Jacobians, eq. (8),
//! joint-limit cost, one contact (F_p after the filter stage's threshold, eq. (35)) and the nullspace feedback controller
//! (31) with all extensions, the limiter and eq. (15)), plus the baseline step for comparison.
//!
//! After criterion, a manual loop prints the median, p99 and max of single steps.

use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use touchplan_kinematics::{Chain, JointVector};
use touchplan_planner::{ContactState, Planner, PlannerConfig, PlannerInput};

fn setup(kind: &str) -> (Planner, PlannerInput) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
    let chain =
        Chain::from_urdf_file(&dir.join("robot/crops9.urdf"), "base_link", "tool0").expect("model");
    let mut cfg = PlannerConfig::load(&dir.join("planner/default.toml")).expect("config");
    cfg.controller = PlannerConfig::from_toml_str(&format!("controller = \"{kind}\""), "bench")
        .expect("kind")
        .controller;
    let v = [
        0.5582, 1.5920, -0.3285, 1.2596, 1.1699, -1.1268, -0.7600, 0.3590, -0.9170,
    ];
    let mut q = JointVector::zeros();
    for (i, x) in v.iter().enumerate() {
        q[i] = *x;
    }
    let mut planner = Planner::new(chain, &cfg).expect("planner");
    planner.start_from(&q, &JointVector::zeros());
    planner.set_goal(Vector3::new(0.5, 0.6, 0.8)).expect("goal");
    let mut input = planner.input_template();
    input.q = q;
    input.contacts[0].state = ContactState::Fresh;
    // F_p after the filter stage's eq. (35) (F_th = 2 N)
    input.contacts[0].force = touchplan_filter::threshold(Vector3::new(1.0, 0.2, 6.0), 2.0);
    (planner, input)
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("planner_step");
    for kind in ["nullspace", "baseline"] {
        let (mut planner, input) = setup(kind);
        group.bench_function(kind, |b| {
            b.iter(|| black_box(planner.step(black_box(&input))))
        });
    }
    // the floor: FK + 3 x 9 Jacobian + weighted pseudoinverse + nullspace projection of a
    // gradient, hand-written on 9-wide nalgebra types (no contact, no trajectory, no status)
    let (planner, input) = setup("nullspace");
    let mut reference = Reference::new(planner.chain().clone());
    group.bench_function("reference_rmrc9", |b| {
        b.iter(|| black_box(reference.step(black_box(&input.q))))
    });
    group.finish();
    if std::env::args().any(|a| a == "--profile-time") {
        return; // profiling one case: no manual loops
    }

    interleaved();

    // single-step distributions (each sample includes the ~20-30 ns timer overhead); on a
    // loaded machine the median is robust where criterion's mean is not
    for kind in ["nullspace", "baseline"] {
        let (mut planner, input) = setup(kind);
        report(kind, || {
            black_box(planner.step(black_box(&input)));
        });
    }
    let (planner, input) = setup("nullspace");
    parts(&planner, &input);
    let chain = planner.chain().clone();
    let tip = chain.tip();
    let contact = input.contacts[0].link;
    report("kinematics only (FK + 2 Jacobians)", || {
        let frames = chain.forward(black_box(&input.q));
        black_box(frames.point_jacobian(&tip, &Vector3::zeros()));
        black_box(frames.point_jacobian(&contact, &Vector3::zeros()));
    });
}

/// The cases in turn, a batch of 1000 calls each per round, 300 rounds: every case sees the
/// same load of a shared machine. Prints per case the median and the best batch (per call) and
/// the median of the per-round ratio to the hand-written floor.
fn interleaved() {
    const BATCH: u32 = 1000;
    const ROUNDS: usize = 300;
    let (mut nullspace, input) = setup("nullspace");
    let (mut baseline, _) = setup("baseline");
    let mut reference = Reference::new(nullspace.chain().clone());
    let mut times = vec![[0.0f64; 3]; ROUNDS];
    for t in times.iter_mut() {
        let batch = |f: &mut dyn FnMut()| {
            let t0 = Instant::now();
            for _ in 0..BATCH {
                f();
            }
            t0.elapsed().as_nanos() as f64 / f64::from(BATCH)
        };
        t[0] = batch(&mut || {
            black_box(nullspace.step(black_box(&input)));
        });
        t[1] = batch(&mut || {
            black_box(baseline.step(black_box(&input)));
        });
        t[2] = batch(&mut || {
            black_box(reference.step(black_box(&input.q)));
        });
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    for (k, name) in ["nullspace", "baseline", "reference_rmrc9"]
        .iter()
        .enumerate()
    {
        let mut v: Vec<f64> = times.iter().map(|t| t[k]).collect();
        let best = v.iter().copied().fold(f64::INFINITY, f64::min);
        let mut ratio: Vec<f64> = times.iter().map(|t| t[k] / t[2]).collect();
        println!(
            "interleaved {name}: median {:.0} ns, best batch {best:.0} ns per call, {:.2}x the floor (median of rounds)",
            median(&mut v),
            median(&mut ratio)
        );
    }
}

/// A minimal RMRC step on the chain's own 9 joints (the floor a planner step is compared with).
struct Reference {
    chain: Chain,
    frames: touchplan_kinematics::LinkFrames,
}

impl Reference {
    fn new(chain: Chain) -> Self {
        Self {
            chain,
            frames: Default::default(),
        }
    }

    fn step(&mut self, q: &JointVector) -> nalgebra::SVector<f64, 9> {
        use nalgebra::{Matrix3, SMatrix, SVector};
        self.chain.forward_into(q, &mut self.frames);
        let (w, j16) = self
            .frames
            .point_jacobian(&self.chain.tip(), &Vector3::zeros());
        let j: SMatrix<f64, 3, 9> = j16.fixed_view::<3, 9>(0, 0).into_owned();
        let w_inv = SVector::<f64, 9>::from_element(1.0);
        let j_winv = SMatrix::<f64, 3, 9>::from_fn(|r, c| j[(r, c)] * w_inv[c]);
        let a: Matrix3<f64> = j_winv * j.transpose();
        let a_inv = a.try_inverse().unwrap_or_else(Matrix3::zeros);
        let pinv: SMatrix<f64, 9, 3> = j_winv.transpose() * a_inv;
        let v = (Vector3::new(0.5, 0.6, 0.8) - w) * 10.0;
        let grad = SVector::<f64, 9>::from_fn(|i, _| 0.1 * (q[i] - 0.2));
        let wg = w_inv.component_mul(&grad);
        pinv * v - 0.05 * (wg - pinv * (j_winv * grad))
    }
}

/// Where the time of a step goes: the building blocks on their own.
fn parts(planner: &Planner, input: &PlannerInput) {
    use touchplan_planner::framework::{ContactProjection, SystemInputs, joint_velocity};
    use touchplan_planner::rmrc::{Damping, Resolved, sym3_min_eigenvalue};
    let chain = planner.chain().clone();
    let frames = chain.forward(&input.q);
    let (_, jw) = frames.point_jacobian(&chain.tip(), &Vector3::zeros());
    let (_, jp) = frames.point_jacobian(&input.contacts[0].link, &Vector3::zeros());
    let w_inv = touchplan_planner::active_mask(9);
    let d = Damping::default();
    report("empty (timer overhead)", || {});
    report("Resolved::new (eq. 8)", || {
        black_box(Resolved::new(black_box(&jw), &w_inv, &d).expect("regular"));
    });
    let r = Resolved::new(&jw, &w_inv, &d).expect("regular");
    println!(
        "at this configuration: sigma_min {:.4} (damping threshold {}), lambda^2 {:e}",
        r.sigma_min(),
        d.threshold,
        r.lambda_sq()
    );
    let a = jw * jw.transpose();
    report("sym3_min_eigenvalue (only near singularities)", || {
        black_box(sym3_min_eigenvalue(black_box(&a)));
    });
    let qt = r.apply_pinv(&Vector3::new(0.1, 0.0, 0.0));
    let dir = Vector3::new(0.0, 0.0, 1.0);
    report("ContactProjection::new (eqs. 24-27)", || {
        black_box(ContactProjection::new(&r, &jw, black_box(&jp), &dir, &qt));
    });
    let inp = SystemInputs::default();
    report("joint_velocity (eq. 15)", || {
        black_box(joint_velocity(
            &r,
            black_box(&Vector3::new(0.1, 0.0, 0.0)),
            &inp,
        ));
    });
    report("N_w g", || {
        black_box(r.project(black_box(&qt)));
    });
    let cfg = PlannerConfig::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/planner/default.toml"),
    )
    .expect("config");
    let filter = cfg.stiffness.filter_spec().design().expect("filter");
    let mut est =
        touchplan_planner::stiffness::StiffnessEstimator::new(cfg.stiffness.settings(), filter);
    let f = Vector3::new(0.0, 0.0, 4.0);
    report("StiffnessEstimator::update", || {
        est.update(black_box(&Vector3::new(1e-5, 0.0, 2e-5)), Some(&f), 1e-3);
    });
    let mut traj = *planner.trajectory();
    report("Trajectory advance + sample", || {
        traj.advance(black_box(1e-6));
        black_box(traj.sample());
    });
    let mut quiet = planner.clone();
    let mut absent = *input;
    absent.contacts[0].state = touchplan_planner::ContactState::Absent;
    report("step without contact", || {
        black_box(quiet.step(black_box(&absent)));
    });
}

fn report(name: &str, mut f: impl FnMut()) {
    const N: usize = 200_000;
    let mut samples = Vec::with_capacity(N);
    for _ in 0..10_000 {
        f();
    }
    for _ in 0..N {
        let t0 = Instant::now();
        f();
        samples.push(t0.elapsed().as_nanos() as u64);
    }
    samples.sort_unstable();
    let pct = |p: f64| samples[((samples.len() - 1) as f64 * p) as usize];
    println!(
        "{name}: {N} single calls: median {} ns, p99 {} ns, p99.9 {} ns, max {} ns",
        pct(0.5),
        pct(0.99),
        pct(0.999),
        samples[N - 1]
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
