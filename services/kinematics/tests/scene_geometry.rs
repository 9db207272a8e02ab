//! The suggested set-up of the paper's elastic-band experiment (config/robot/README.md), checked
//! on the default model: a minimum-norm RMRC (eq. (8) with W = I, no nullspace term) along the
//! straight end-effector line drives the centre of link 4 into a vertical band; the 6-D
//! nullspace can move link 4 back out of the band early on, but near the end of the line even a
//! converged nullspace descent leaves it in contact (the paper: neither controller removes the
//! contact completely).

mod common;

use nalgebra::{SMatrix, Vector2, Vector3};
use touchplan_kinematics::{Chain, JointVector, MAX_JOINTS, PositionJacobian};

type Pinv = SMatrix<f64, MAX_JOINTS, 3>;
type Square = SMatrix<f64, MAX_JOINTS, MAX_JOINTS>;

/// q0 of the README.
const Q0: [f64; 9] = [0.62, -0.27, -0.72, 0.82, 0.0, 0.51, 0.0, 0.37, 0.0];
/// End-effector line: from w(q0) by this displacement (base frame, horizontal), in 5 s.
const LINE: [f64; 3] = [0.24, 0.42, 0.0];
const DURATION: f64 = 5.0;
/// The band: a vertical line through (x, y), pushed along the horizontal normal N_BAND.
const BAND_XY: [f64; 2] = [0.575, -0.05];
const N_BAND: [f64; 2] = [0.4, 0.92];
/// Half-width of link 4's tactile cover (box 0.12 m): the band touches the cover this far
/// before it reaches the centre.
const COVER_HALF_WIDTH: f64 = 0.06;
const STIFFNESS: f64 = 60.0;

struct Band {
    b: Vector2<f64>,
    n: Vector3<f64>,
}

impl Band {
    fn new() -> Self {
        let n = Vector2::from(N_BAND).normalize();
        Self {
            b: Vector2::from(BAND_XY),
            n: Vector3::new(n.x, n.y, 0.0),
        }
    }
    /// Band deflection at the centre of link 4 (> 0: in contact), m.
    fn deflection(&self, c: &Vector3<f64>) -> f64 {
        self.n.xy().dot(&(c.xy() - self.b)) + COVER_HALF_WIDTH
    }
}

fn q_of(values: &[f64]) -> JointVector {
    let mut q = JointVector::zeros();
    q.rows_mut(0, values.len()).copy_from_slice(values);
    q
}

/// Minimum-norm pseudoinverse J^T (J J^T)^-1 of a full-rank 3 x n Jacobian.
fn pinv(j: &PositionJacobian) -> Pinv {
    let jjt_inv = (j * j.transpose())
        .try_inverse()
        .expect("J J^T invertible (not singular)");
    j.transpose() * jjt_inv
}

fn sigma_min(j: &PositionJacobian) -> f64 {
    let ev = (j * j.transpose()).symmetric_eigenvalues();
    ev.min().max(0.0).sqrt()
}

fn margin(chain: &Chain, q: &JointVector) -> f64 {
    (0..chain.dof())
        .map(|i| (q[i] - chain.lower_limits()[i]).min(chain.upper_limits()[i] - q[i]))
        .fold(f64::INFINITY, f64::min)
}

struct Run {
    qs: Vec<JointVector>,
    deflection: Vec<f64>,
    max_track_err: f64,
    min_sigma: f64,
    min_margin: f64,
}

/// Eq. (8) with W = I, alpha = 0, drift compensation beta, quintic timing, 1 ms Euler steps.
fn baseline(chain: &Chain, band: &Band, q0: &JointVector, w1: &Vector3<f64>) -> Run {
    let tip = chain.tip();
    let c4 = chain.link("tactile_link4").expect("tactile_link4");
    let w0 = chain.forward(q0).point(&tip, &Vector3::zeros());
    let beta = 50.0;
    let dt = 1e-3;
    let steps = (DURATION / dt).round() as usize;
    let mut q = *q0;
    let mut run = Run {
        qs: Vec::new(),
        deflection: Vec::new(),
        max_track_err: 0.0,
        min_sigma: f64::INFINITY,
        min_margin: f64::INFINITY,
    };
    for k in 0..=steps {
        let s = k as f64 / steps as f64;
        let sig = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
        let dsig = 30.0 * s * s * (1.0 - s) * (1.0 - s) / DURATION;
        let wd = w0 + (w1 - w0) * sig;
        let wd_dot = (w1 - w0) * dsig;
        let f = chain.forward(&q);
        let (w, jw) = f.point_jacobian(&tip, &Vector3::zeros());
        run.qs.push(q);
        run.deflection
            .push(band.deflection(&f.point(&c4, &Vector3::zeros())));
        run.max_track_err = run.max_track_err.max((wd - w).norm());
        run.min_sigma = run.min_sigma.min(sigma_min(&jw));
        run.min_margin = run.min_margin.min(margin(chain, &q));
        if k == steps {
            break;
        }
        let qd = pinv(&jw) * (wd_dot + (wd - w) * beta);
        q += qd * dt;
    }
    run
}

/// Nullspace-only descent of the band deflection with the tip held where it is: steps along
/// `-N J_p^T n` (at most 0.01 rad per step), joint limits clamped, the tip re-projected by a few
/// Newton steps. Converges to what any local nullspace controller can reach from `q`.
fn nullspace_descent(chain: &Chain, band: &Band, q: &JointVector) -> (JointVector, f64, f64) {
    let tip = chain.tip();
    let c4 = chain.link("tactile_link4").expect("tactile_link4");
    let goal = chain.forward(q).point(&tip, &Vector3::zeros());
    let mut q = *q;
    for _ in 0..600 {
        let f = chain.forward(&q);
        let jw = f.jacobian(&tip, &Vector3::zeros());
        let jp = f.jacobian(&c4, &Vector3::zeros());
        let n_w = Square::identity() - pinv(&jw) * jw;
        let g = -(n_w * (jp.transpose() * band.n));
        let gmax = g.amax();
        if gmax < 1e-7 {
            break;
        }
        q = chain.clamp_to_limits(&(q + g * (0.01 / gmax)));
        for i in 0..chain.dof() {
            q[i] = q[i].clamp(
                chain.lower_limits()[i] + 1e-3,
                chain.upper_limits()[i] - 1e-3,
            );
        }
        for _ in 0..5 {
            let f = chain.forward(&q);
            let (w, jw) = f.point_jacobian(&tip, &Vector3::zeros());
            q += pinv(&jw) * (goal - w);
        }
    }
    let f = chain.forward(&q);
    let err = (f.point(&tip, &Vector3::zeros()) - goal).norm();
    (q, band.deflection(&f.point(&c4, &Vector3::zeros())), err)
}

/// k_n of eq. (25) with the band normal as force direction: how strongly the nullspace can
/// move the contact point along the force.
fn k_n(chain: &Chain, band: &Band, q: &JointVector) -> f64 {
    let f = chain.forward(q);
    let jw = f.jacobian(&chain.tip(), &Vector3::zeros());
    let jp = f.jacobian(
        &chain.link("tactile_link4").expect("tactile_link4"),
        &Vector3::zeros(),
    );
    let n_w = Square::identity() - pinv(&jw) * jw;
    (band.n.transpose() * jp * n_w * jp.transpose() * band.n)[(0, 0)]
}

#[test]
fn elastic_band_setup_is_hit_and_only_partly_evadable() {
    let chain = common::default_model();
    let band = Band::new();
    let q0 = q_of(&Q0);
    let f0 = chain.forward(&q0);
    let w0 = f0.point(&chain.tip(), &Vector3::zeros());
    let w1 = w0 + Vector3::from(LINE);
    let c0 = f0.point(
        &chain.link("tactile_link4").expect("tactile_link4"),
        &Vector3::zeros(),
    );
    eprintln!(
        "w0 = {w0:.4?}, w1 = {w1:.4?}, line length {:.3} m",
        (w1 - w0).norm()
    );
    eprintln!("centre of link 4 at q0: {c0:.4?}");

    // q0: not singular, away from the limits, free of the band.
    let sigma0 = sigma_min(&f0.jacobian(&chain.tip(), &Vector3::zeros()));
    assert!(sigma0 > 0.3, "q0 near-singular: sigma_min {sigma0}");
    assert!(margin(&chain, &q0) >= 0.3, "q0 near a limit");
    let d0 = band.deflection(&c0);
    assert!(d0 < 0.0, "q0 already touches the band: deflection {d0}");

    // Baseline: the tip follows the line, link 4 runs into the band.
    let run = baseline(&chain, &band, &q0, &w1);
    let n = run.qs.len() - 1;
    let enter = run
        .deflection
        .iter()
        .position(|&d| d > 0.0)
        .expect("link 4 hits the band");
    let (k_max, d_max) =
        run.deflection
            .iter()
            .copied()
            .enumerate()
            .fold(
                (0, f64::NEG_INFINITY),
                |a, (k, d)| if d > a.1 { (k, d) } else { a },
            );
    eprintln!(
        "baseline: contact from {:.0}% of the line, peak deflection {:.4} m = {:.2} N at {:.0}%, \
         tracking err max {:.2e} m, sigma_min {:.3}, limit margin {:.3}",
        100.0 * enter as f64 / n as f64,
        d_max,
        STIFFNESS * d_max,
        100.0 * k_max as f64 / n as f64,
        run.max_track_err,
        run.min_sigma,
        run.min_margin,
    );
    let c4 = chain.link("tactile_link4").expect("tactile_link4");
    let centre_at = |k: usize| chain.forward(&run.qs[k]).point(&c4, &Vector3::zeros());
    let cross = run
        .deflection
        .iter()
        .position(|&d| d >= COVER_HALF_WIDTH)
        .expect("the centre of link 4 crosses the band line");
    eprintln!(
        "cover touches the band at {:.0}% with the centre at {:.4?}; the centre crosses the band \
         line at {:.0}% at {:.4?}; end of line: centre {:.4?}, q = {:.3?}",
        100.0 * enter as f64 / n as f64,
        centre_at(enter),
        100.0 * cross as f64 / n as f64,
        centre_at(cross),
        centre_at(n),
        run.qs[n].rows(0, chain.dof()).as_slice()
    );
    assert!(run.max_track_err < 1e-3, "tip leaves the line");
    assert!(run.min_sigma > 0.1, "the line passes near a singularity");
    assert!(run.min_margin > 0.2, "the line runs into a joint limit");
    assert!(
        (0.1..0.4).contains(&(enter as f64 / n as f64)),
        "contact starts at {enter}/{n}"
    );
    assert!(
        STIFFNESS * d_max > 7.0,
        "baseline force only {} N",
        STIFFNESS * d_max
    );

    // The nullspace keeps authority along the force direction throughout the contact, but it
    // thins out as the arm stretches towards the end of the line.
    let kn_enter = k_n(&chain, &band, &run.qs[enter]);
    for k in (enter..=n).step_by(500).chain([n]) {
        let kn = k_n(&chain, &band, &run.qs[k]);
        eprintln!(
            "k_n (eq. 25) at {:.0}%: {kn:.4} m^2",
            100.0 * k as f64 / n as f64
        );
        assert!(
            kn > 0.002,
            "k_n = {kn} at step {k}: nullspace cannot move link 4 along the force"
        );
    }
    let kn_end = k_n(&chain, &band, &run.qs[n]);
    assert!(
        kn_end < 0.3 * kn_enter,
        "k_n {kn_enter} -> {kn_end}: the nullspace does not thin out"
    );

    // Mid-line the nullspace could still take link 4 out of the band ...
    let k_mid = (0.6 * n as f64) as usize;
    let (_, d_mid, err_mid) = nullspace_descent(&chain, &band, &run.qs[k_mid]);
    eprintln!(
        "nullspace descent at 60%: deflection {:.4} -> {d_mid:.4} m (tip moved {err_mid:.1e})",
        run.deflection[k_mid]
    );
    assert!(err_mid < 1e-9);
    assert!(d_mid < 0.0, "mid-line the nullspace should clear the band");

    // ... but at the end of the line it moves link 4 away without clearing the band.
    let (q_end, d_end, err_end) = nullspace_descent(&chain, &band, &run.qs[n]);
    eprintln!(
        "nullspace descent at the end: deflection {:.4} -> {d_end:.4} m = {:.2} N (tip moved {err_end:.1e}), q = {:.3?}",
        run.deflection[n],
        STIFFNESS * d_end,
        q_end.rows(0, chain.dof()).as_slice()
    );
    assert!(err_end < 1e-9);
    assert!(
        d_end < 0.8 * run.deflection[n],
        "nullspace barely moves link 4 away"
    );
    assert!(
        d_end > 0.04,
        "nullspace clears the band at the end: {d_end}"
    );
}
