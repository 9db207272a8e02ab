//! The secondary costs of eq. (9) on the 9-DOF model: gradients against central finite
//! differences of the cost values (the kinematics only gives positions for the FD side).
#![allow(clippy::unwrap_used)]

mod common;

use common::{chain, q_test};
use nalgebra::Vector3;
use touchplan_kinematics::JointVector;
use touchplan_planner::costs::{Capsule, CollisionCost, JointLimitCost, JointLimitKind, RobotBody};

fn fd_gradient(f: impl Fn(&JointVector) -> f64, q: &JointVector, dof: usize) -> JointVector {
    let mut g = JointVector::zeros();
    for i in 0..dof {
        let h = 1e-6;
        let mut qp = *q;
        qp[i] += h;
        let mut qm = *q;
        qm[i] -= h;
        g[i] = (f(&qp) - f(&qm)) / (2.0 * h);
    }
    g
}

#[test]
fn collision_gradient_matches_finite_differences() {
    let c = chain();
    let q = q_test();
    let frames = c.forward(&q);
    let l4 = c.link("link4").unwrap();
    let l6 = c.link("link6").unwrap();
    let bodies = [
        RobotBody {
            link: l4,
            capsule: Capsule {
                a: Vector3::zeros(),
                b: Vector3::new(0.35, 0.0, 0.0),
                radius: 0.05,
            },
        },
        RobotBody {
            link: l6,
            capsule: Capsule::sphere(Vector3::new(0.1, 0.0, 0.0), 0.04),
        },
    ];
    // obstacles placed near the bodies so that every pair is active (d < d_act)
    let p4 = frames.point(&l4, &Vector3::new(0.2, 0.0, 0.0));
    let p6 = frames.point(&l6, &Vector3::new(0.1, 0.0, 0.0));
    let obstacles = [
        Capsule::sphere(p4 + Vector3::new(0.03, 0.12, 0.05), 0.03),
        Capsule {
            a: p6 + Vector3::new(-0.2, 0.1, 0.08),
            b: p6 + Vector3::new(0.2, 0.1, 0.1),
            radius: 0.02,
        },
    ];
    let cost = CollisionCost::new(&bodies, &obstacles, 0.3).unwrap();
    let value = |q: &JointVector| cost.value(&c.forward(q));
    assert!(value(&q) > 0.0 && cost.min_clearance(&frames) < 0.3);
    let g = cost.gradient(&frames);
    let fd = fd_gradient(value, &q, 9);
    assert!(g.norm() > 1e-2);
    assert!(
        (g - fd).amax() < 1e-6 * (1.0 + g.amax()),
        "analytic {g:?}\nfd {fd:?}"
    );
    for i in 9..16 {
        assert_eq!(g[i], 0.0);
    }
    // descending the gradient increases the clearance
    let q2 = q - g * 1e-3;
    assert!(cost.min_clearance(&c.forward(&q2)) > cost.min_clearance(&frames));
}

#[test]
fn joint_limit_gradients_on_the_model_match_finite_differences() {
    let c = chain();
    let q = q_test();
    for kind in [JointLimitKind::MidRange, JointLimitKind::Barrier] {
        let cost = JointLimitCost::new(kind, c.lower_limits(), c.upper_limits(), c.dof());
        let g = cost.gradient(&q);
        let fd = fd_gradient(|q| cost.value(q), &q, 9);
        assert!((g - fd).amax() < 1e-5 * (1.0 + g.amax()), "{kind:?}");
    }
}
