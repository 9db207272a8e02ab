//! Forward kinematics and position Jacobians against pinocchio 4.1 (reference vectors written by
//! `tests/oracle/gen_pinocchio.py`: WORLD frame, LOCAL_WORLD_ALIGNED linear part).

mod common;

use std::collections::BTreeMap;

use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;
use touchplan_kinematics::{Chain, JointVector, MAX_JOINTS};

#[derive(Deserialize)]
struct Oracle {
    urdf: String,
    base: String,
    tip: String,
    joints: Vec<String>,
    samples: Vec<Sample>,
}

#[derive(Deserialize)]
struct Sample {
    q: Vec<f64>,
    frames: BTreeMap<String, Frame>,
    points: Vec<Point>,
}

#[derive(Deserialize)]
struct Frame {
    position: [f64; 3],
    rotation: [[f64; 3]; 3],
}

#[derive(Deserialize)]
struct Point {
    link: String,
    p_local: [f64; 3],
    position: [f64; 3],
    jacobian: Vec<Vec<f64>>,
}

const TOL: f64 = 1e-12;

fn check(json: &str) {
    let oracle: Oracle = serde_json::from_str(json).expect("oracle JSON parses");
    let path = common::crate_path(&format!("../../{}", oracle.urdf));
    let chain = Chain::from_urdf_file(&path, &oracle.base, &oracle.tip).expect("model loads");
    let names: Vec<&str> = chain.joints().iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, oracle.joints, "actuated joint order");
    assert!(oracle.samples.len() >= 10);
    let mut worst: f64 = 0.0;
    for s in &oracle.samples {
        let mut q = JointVector::zeros();
        q.rows_mut(0, s.q.len()).copy_from_slice(&s.q);
        let frames = chain.forward(&q);
        for (name, f) in &s.frames {
            let link = chain
                .link(name)
                .unwrap_or_else(|| panic!("frame {name} known"));
            let iso = frames.isometry(&link);
            let dp = (iso.translation.vector - Vector3::from(f.position)).norm();
            let r_ref = Matrix3::from_fn(|r, c| f.rotation[r][c]);
            let dr = (iso.rotation.to_rotation_matrix().matrix() - r_ref).norm();
            assert!(
                dp < TOL && dr < TOL,
                "{name}: position err {dp:e}, rotation err {dr:e}"
            );
            worst = worst.max(dp).max(dr);
        }
        for p in &s.points {
            let link = chain
                .link(&p.link)
                .unwrap_or_else(|| panic!("link {} known", p.link));
            let (pos, jac) = frames.point_jacobian(&link, &Vector3::from(p.p_local));
            let dp = (pos - Vector3::from(p.position)).norm();
            assert!(dp < TOL, "{}: point err {dp:e}", p.link);
            for r in 0..3 {
                for c in 0..MAX_JOINTS {
                    let expect = if c < chain.dof() {
                        p.jacobian[r][c]
                    } else {
                        0.0
                    };
                    let d = (jac[(r, c)] - expect).abs();
                    assert!(
                        d < TOL,
                        "{}: J[{r},{c}] = {} vs pinocchio {expect}",
                        p.link,
                        jac[(r, c)]
                    );
                    worst = worst.max(d);
                }
            }
        }
    }
    eprintln!("{}: worst deviation from pinocchio {worst:e}", oracle.urdf);
}

#[test]
fn crops9_matches_pinocchio() {
    check(include_str!("oracle/crops9.json"));
}

#[test]
fn arm7_matches_pinocchio() {
    check(include_str!("oracle/arm7.json"));
}
