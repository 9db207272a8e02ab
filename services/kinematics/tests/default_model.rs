//! The default model `config/robot/crops9.urdf` is what config/robot/README.md says, and the
//! helpers around the hot path behave.

mod common;

use nalgebra::Vector3;
use touchplan_kinematics::geometry::Shape;
use touchplan_kinematics::{JointKind, JointVector, LinkFrames};

#[test]
fn joints_and_frames_match_the_readme() {
    let chain = common::default_model();
    assert_eq!(chain.dof(), 9);
    let names: Vec<&str> = chain.joints().iter().map(|j| j.name.as_str()).collect();
    assert_eq!(
        names,
        (1..=9).map(|i| format!("joint{i}")).collect::<Vec<_>>()
    );
    assert_eq!(chain.joints()[0].kind, JointKind::Prismatic);
    assert_eq!(chain.joints()[0].axis, Vector3::z());
    assert_eq!(
        (chain.joints()[0].lower, chain.joints()[0].upper),
        (0.0, 1.0)
    );
    assert_eq!(chain.joints()[0].max_velocity, 0.5);
    for j in &chain.joints()[1..] {
        assert_eq!(j.kind, JointKind::Revolute);
        assert!(j.max_velocity <= 2.0 && j.is_bounded(), "{}", j.name);
    }
    for i in 1..=9 {
        assert_eq!(chain.link(&format!("link{i}")).map(|l| l.index), Some(i));
    }
    assert_eq!(chain.link("base_link").map(|l| l.index), Some(0));
    let t4 = chain.link("tactile_link4").expect("tactile_link4");
    assert_eq!(t4.index, 4);
    assert_eq!(t4.offset.translation.vector, Vector3::new(0.175, 0.0, 0.0));
    assert_eq!(chain.tip().index, 9);
    assert!(chain.link("nope").is_none());
    assert_eq!(chain.joint_index("joint4"), Some(3));
    assert_eq!(
        (chain.base_name(), chain.tip_name()),
        ("base_link", "tool0")
    );

    // Stretched at q = 0 along +x: shoulder at (0.15, 0, 0.53), reach 1.35 m.
    let f = chain.forward(&JointVector::zeros());
    let tip = f.point(&chain.tip(), &Vector3::zeros());
    assert!(
        (tip - Vector3::new(1.5, 0.0, 0.53)).norm() < 1e-12,
        "{tip:?}"
    );
    let c = f.point(&t4, &Vector3::zeros());
    assert!((c - Vector3::new(0.625, 0.0, 0.53)).norm() < 1e-12, "{c:?}");
}

#[test]
fn collision_shapes_are_loaded() {
    let chain = common::default_model();
    let shapes = chain.collisions();
    assert_eq!(shapes.len(), 10);
    let cover = shapes
        .iter()
        .find(|c| c.link == "link4")
        .expect("link4 collision");
    assert_eq!(
        cover.shape,
        Shape::Box {
            size: Vector3::new(0.35, 0.12, 0.12)
        }
    );
    assert_eq!(cover.frame.index, 4);
    // the cover box is centred on tactile_link4
    let t4 = chain.link("tactile_link4").expect("tactile_link4");
    assert_eq!(cover.frame.offset, t4.offset);
    let l5 = shapes
        .iter()
        .find(|c| c.link == "link5")
        .expect("link5 collision");
    assert!(
        matches!(l5.shape, Shape::Cylinder { radius, length } if radius == 0.05 && length == 0.10)
    );
}

#[test]
fn helpers_clamp_scale_and_check() {
    let chain = common::default_model();
    let mut q = chain.mid_configuration();
    assert!(chain.within_limits(&q, 0.0));
    assert_eq!(q[0], 0.5);
    q[0] = 2.0;
    q[3] = -9.0;
    q[12] = 5.0; // beyond dof
    let c = chain.clamp_to_limits(&q);
    assert_eq!((c[0], c[3], c[12]), (1.0, -2.4, 0.0));
    assert!(!chain.within_limits(&q, 1e-9) && chain.within_limits(&c, 0.0));

    let mut qd = JointVector::zeros();
    qd[0] = 1.0; // lift limit 0.5 m/s
    qd[5] = 1.0;
    assert_eq!(chain.velocity_scale(&qd), 0.5);
    qd[0] = 0.1;
    assert_eq!(chain.velocity_scale(&qd), 1.0);

    q[2] = f64::NAN;
    assert_eq!(chain.check(&q), Err(2));
    assert!(
        chain.clamp_to_limits(&q)[2].is_nan(),
        "NaN must not be clamped into range"
    );
    q[2] = 0.0;
    assert_eq!(chain.check(&q), Ok(()));
    q[13] = f64::NAN; // beyond dof: ignored
    assert_eq!(chain.check(&q), Ok(()));
}

#[test]
fn entries_beyond_dof_are_ignored_and_forward_into_matches() {
    let chain = common::default_model();
    let q = chain.mid_configuration();
    let mut q_junk = q;
    for i in chain.dof()..q.len() {
        q_junk[i] = 123.0;
    }
    let a = chain.forward(&q);
    let b = chain.forward(&q_junk);
    // a buffer that held a longer chain before
    let arm7 = common::arm7();
    let mut buf = LinkFrames::default();
    arm7.forward_into(&JointVector::from_element(0.3), &mut buf);
    chain.forward_into(&q, &mut buf);
    for name in chain.link_names() {
        let l = chain.link(name).expect("known");
        let p = Vector3::new(0.1, -0.2, 0.3);
        assert_eq!(a.point(&l, &p), b.point(&l, &p));
        assert_eq!(a.jacobian(&l, &p), buf.jacobian(&l, &p));
        assert_eq!(a.isometry(&l), buf.isometry(&l));
    }
    assert_eq!(buf.dof(), 9);
    assert_eq!(buf.joint_axis(12), Vector3::zeros());
}

#[test]
fn no_configuration_reaches_past_the_reach_bound() {
    let chain = common::default_model();
    let reach = chain.reach();
    assert!(reach.is_finite() && reach > 0.5, "{reach}");
    // Random configurations within the limits (a small LCG, deterministic), and the corners.
    let mut x = 12345u64;
    let mut best: f64 = 0.0;
    for _ in 0..20_000 {
        let mut q = JointVector::zeros();
        for i in 0..chain.dof() {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = (x >> 11) as f64 / (1u64 << 53) as f64;
            q[i] =
                chain.lower_limits()[i] + u * (chain.upper_limits()[i] - chain.lower_limits()[i]);
        }
        let p = chain.forward(&q).point(&chain.tip(), &Vector3::zeros());
        best = best.max(p.norm());
        assert!(
            p.norm() <= reach + 1e-9,
            "|tip| {} > reach {reach} at {q:?}",
            p.norm()
        );
    }
    // The bound is not absurdly loose: some sampled pose gets within 40 % of it.
    assert!(best > 0.6 * reach, "best {best} of reach {reach}");
}

#[test]
fn the_tip_speed_bound_covers_full_joint_speed() {
    let chain = common::default_model();
    let bound = chain.max_tip_speed();
    let q = chain.mid_configuration();
    let h = 1e-6;
    let mut qd = JointVector::zeros();
    for i in 0..chain.dof() {
        qd[i] = chain.velocity_limits()[i];
    }
    // The tip speed at full joint speed (finite differences of the forward kinematics), every
    // sign pattern of the first four joints.
    for signs in 0..16u32 {
        let mut v = qd;
        for i in 0..4 {
            if signs & (1 << i) != 0 {
                v[i] = -v[i];
            }
        }
        let p0 = chain.forward(&q).point(&chain.tip(), &Vector3::zeros());
        let p1 = chain
            .forward(&(q + v * h))
            .point(&chain.tip(), &Vector3::zeros());
        let speed = (p1 - p0).norm() / h;
        assert!(speed <= bound, "{speed} > {bound}");
    }
}
