//! The analytic position Jacobian against central finite differences of `point`.

mod common;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use touchplan_kinematics::{Chain, MAX_JOINTS};

fn check_chain(chain: &Chain, links: &[&str], seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let h = 1e-6;
    let mut checked = 0;
    for _ in 0..50 {
        let q = common::random_q(chain, &mut rng);
        let frames = chain.forward(&q);
        for name in links {
            let link = chain.link(name).unwrap_or_else(|| panic!("link {name}"));
            let p_local = Vector3::new(
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
            );
            let jac = frames.jacobian(&link, &p_local);
            for i in 0..MAX_JOINTS {
                let col = jac.column(i).into_owned();
                if i >= link.index || i >= chain.dof() {
                    assert_eq!(col, Vector3::zeros(), "{name}: column {i} must be zero");
                    continue;
                }
                let (mut qp, mut qm) = (q, q);
                qp[i] += h;
                qm[i] -= h;
                let fd = (chain.forward(&qp).point(&link, &p_local)
                    - chain.forward(&qm).point(&link, &p_local))
                    / (2.0 * h);
                let err = (fd - col).norm();
                assert!(
                    err < 1e-7,
                    "{name} column {i}: analytic {col:?} fd {fd:?} err {err:e}"
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 100);
}

#[test]
fn default_model_matches_finite_differences() {
    let chain = common::default_model();
    check_chain(
        &chain,
        &["link2", "link4", "tactile_link4", "link6", "link9", "tool0"],
        1,
    );
}

#[test]
fn arm7_matches_finite_differences() {
    let chain = common::arm7();
    check_chain(&chain, &["link3", "link5", "sensor5", "ee_link"], 2);
}

#[test]
fn point_jacobian_agrees_with_separate_calls() {
    let chain = common::default_model();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let q = common::random_q(&chain, &mut rng);
    let f = chain.forward(&q);
    let link = chain.link("tactile_link4").expect("tactile_link4");
    let p = Vector3::new(0.01, 0.06, -0.02);
    let (pt, jac) = f.point_jacobian(&link, &p);
    assert_eq!(pt, f.point(&link, &p));
    assert_eq!(jac, f.jacobian(&link, &p));
    assert!((pt - f.isometry(&link).transform_point(&p.into()).coords).norm() < 1e-14);
}

#[test]
fn jacobian_transpose_product_matches_the_jacobian() {
    for (chain, links) in [
        (common::default_model(), ["link2", "tactile_link4", "tool0"]),
        (common::arm7(), ["link3", "sensor5", "ee_link"]),
    ] {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for _ in 0..50 {
            let q = common::random_q(&chain, &mut rng);
            let f = chain.forward(&q);
            for name in links {
                let link = chain.link(name).expect("link");
                let p = Vector3::new(
                    rng.random_range(-0.2..0.2),
                    rng.random_range(-0.2..0.2),
                    rng.random_range(-0.2..0.2),
                );
                let v = Vector3::new(
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-5.0..5.0),
                );
                let (pt, jt_v) = f.point_jacobian_transpose_mul(&link, &p, &v);
                let (pj, jac) = f.point_jacobian(&link, &p);
                assert_eq!(pt, pj);
                let reference = jac.transpose() * v;
                assert!(
                    (jt_v - reference).amax() <= 1e-12 * reference.amax().max(1.0),
                    "{name}: {jt_v:?} vs {reference:?}"
                );
                for i in link.index.min(chain.dof())..MAX_JOINTS {
                    assert_eq!(jt_v[i], 0.0, "{name}: entry {i}");
                }
            }
        }
    }
}
