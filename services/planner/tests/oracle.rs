//! eq. (8) and eqs. (24)-(27), (30)-(31) against reference values from numpy/scipy
//! (`tests/oracle/gen_oracle.py`, committed output `tests/oracle/rmrc_oracle.json`).
#![allow(clippy::unwrap_used)]

use nalgebra::Vector3;
use serde::Deserialize;
use touchplan_planner::feedback::SecondOrder;
use touchplan_planner::framework::ContactProjection;
use touchplan_planner::rmrc::{Damping, Resolved};
use touchplan_planner::{JointVector, PositionJacobian};

#[derive(Deserialize)]
struct Case {
    j_w: Vec<Vec<f64>>,
    j_p: Vec<Vec<f64>>,
    weights: Vec<f64>,
    direction: Vec<f64>,
    w_dot: Vec<f64>,
    pinv: Vec<Vec<f64>>,
    nullspace: Vec<Vec<f64>>,
    x_dot_d_eff: f64,
    k_n: f64,
    k_t: f64,
    k_j: f64,
    sigma_min: f64,
}

#[derive(Deserialize)]
struct Response {
    t: Vec<f64>,
    force: Vec<f64>,
    #[serde(rename = "T")]
    t_const: f64,
    d: f64,
    f0: f64,
}

#[derive(Deserialize)]
struct Oracle {
    cases: Vec<Case>,
    response: Response,
}

fn oracle() -> Oracle {
    serde_json::from_str(include_str!("oracle/rmrc_oracle.json")).unwrap()
}

fn jac(rows: &[Vec<f64>]) -> PositionJacobian {
    PositionJacobian::from_fn(|r, c| rows[r].get(c).copied().unwrap_or(0.0))
}

fn v3(v: &[f64]) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

#[test]
fn weighted_pseudoinverse_nullspace_and_contact_gains_match_numpy() {
    let o = oracle();
    assert!(o.cases.len() >= 10);
    for (k, c) in o.cases.iter().enumerate() {
        let dof = c.weights.len();
        let j_w = jac(&c.j_w);
        let j_p = jac(&c.j_p);
        let w_inv = JointVector::from_fn(|i, _| if i < dof { 1.0 / c.weights[i] } else { 0.0 });
        let off = Damping {
            threshold: 0.0,
            lambda_max: 0.0,
        };
        let r = Resolved::new(&j_w, &w_inv, &off).unwrap();
        assert!(
            (r.sigma_min() - c.sigma_min).abs() < 1e-9,
            "case {k}: sigma_min"
        );
        for i in 0..dof {
            for j in 0..3 {
                assert!(
                    (r.pinv()[(i, j)] - c.pinv[i][j]).abs() < 1e-10,
                    "case {k}: pinv[{i}][{j}]"
                );
            }
            for j in 0..dof {
                assert!(
                    (r.nullspace()[(i, j)] - c.nullspace[i][j]).abs() < 1e-10,
                    "case {k}: N[{i}][{j}]"
                );
            }
        }
        let dir = v3(&c.direction);
        let q_task = r.apply_pinv(&v3(&c.w_dot));
        let p = ContactProjection::new(&r, &j_w, &j_p, &dir, &q_task);
        assert!(
            (p.x_dot_d_eff - c.x_dot_d_eff).abs() < 1e-10,
            "case {k}: x_dot (24)"
        );
        assert!((p.k_n - c.k_n.max(0.0)).abs() < 1e-10, "case {k}: k_n (25)");
        assert!((p.k_t - c.k_t).abs() < 1e-10, "case {k}: k_t (26)");
        assert!((p.k_j - c.k_j).abs() < 1e-10, "case {k}: k_j (27)");
    }
}

#[test]
fn analytic_second_order_response_matches_scipy_ode_solution() {
    let r = oracle().response;
    let s = SecondOrder {
        c: 60.0,
        t: r.t_const,
        d: r.d,
    };
    for (t, f) in r.t.iter().zip(&r.force) {
        assert!(
            (s.free_response(r.f0, *t) - f).abs() < 1e-7,
            "t = {t}: {} vs {f}",
            s.free_response(r.f0, *t)
        );
    }
}
