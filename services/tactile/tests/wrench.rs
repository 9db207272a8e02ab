//! Eqs. (1)-(5): known loads through the inverse mapping come back out of the estimator;
//! a numpy/scipy oracle (tests/oracle/gen_oracle.py); gravity compensation; saturation; tare.

mod common;

use common::{assert_vec_close, module, module_with, orientations};
use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::Value;
use touchplan_tactile::{
    ContactMode, Load, Reading, SensorModel, Tare, WrenchError, WrenchEstimator,
};

const EXACT: f64 = 1e-9;
/// Quantization: each count is rounded, an error of at most gain/2 ~ 2.8 mN per sensor.
/// Bounds: |dF| <= 8 * 2.8 mN = 22 mN; |dtau| <= 8 * 2.8 mN * max|r_i| (0.098 m) = 2.2 mN m.
const QUANT_FORCE: f64 = 0.025;
const QUANT_TORQUE: f64 = 0.0025;
/// r_hat with quantization, for |F| >= 3 N: (dtau + |r| dF) / |F| ~ 1.5 mm.
const QUANT_LINE: f64 = 0.002;

fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

/// Known loads: forces along the axes and diagonals at points on the cover surface.
fn known_loads() -> Vec<Load> {
    let points = [
        v(0.0, 0.0, 0.05),
        v(0.07, 0.0, -0.05),
        v(-0.06, 0.05, 0.01),
        v(0.02, -0.05, -0.03),
        v(0.1, 0.01, 0.02),
        v(-0.1, -0.02, 0.0),
    ];
    let dirs = [
        v(1.0, 0.0, 0.0),
        v(-1.0, 0.0, 0.0),
        v(0.0, 1.0, 0.0),
        v(0.0, -1.0, 0.0),
        v(0.0, 0.0, 1.0),
        v(0.0, 0.0, -1.0),
        v(1.0, -2.0, 0.5),
        v(-0.3, 0.4, -1.0),
    ];
    let mut loads = Vec::new();
    for p in points {
        for d in dirs {
            loads.push(Load::force_at(d.normalize() * 4.0, p));
        }
    }
    loads
}

/// The literal eq. (5).
fn eq5(f: &Vector3<f64>, t: &Vector3<f64>) -> Vector3<f64> {
    let c = f.cross(t);
    c / c.norm() * t.norm() / f.norm()
}

#[test]
fn known_forces_recover_force_torque_and_line_of_action_exactly() {
    let m = module();
    let model = SensorModel::new(&m);
    let est = WrenchEstimator::new(&m);
    for rot in orientations() {
        for load in known_loads() {
            let sf = model.sensor_forces(&load, &rot).expect("finite");
            assert_eq!(sf.clipped, 0, "4 N must not saturate: {load:?}");
            let w = est
                .estimate_from_forces(&sf.forces, &rot, 0)
                .expect("finite");
            assert_vec_close("force", &w.force, &load.force, EXACT);
            assert_vec_close("torque", &w.torque, &load.torque(), EXACT);
            let r_hat = w.line_point.expect("4 N is above the line threshold");
            // On the line through the application point along F ...
            let off_line = (r_hat - load.point).cross(&load.force).norm() / load.force.norm();
            assert!(
                off_line < EXACT,
                "r_hat {r_hat:?} is {off_line:e} m off the line of {load:?}"
            );
            // ... and the point of it closest to O: perpendicular to F.
            assert!(r_hat.dot(&load.force).abs() < EXACT);
            assert_vec_close("eq. (5)", &r_hat, &eq5(&w.force, &w.torque), EXACT);
            assert!(!w.is_saturated());
        }
    }
}

#[test]
fn pure_torques_recover_with_no_line_of_action() {
    let m = module();
    let model = SensorModel::new(&m);
    let est = WrenchEstimator::new(&m);
    for t in [
        v(0.2, 0.0, 0.0),
        v(0.0, -0.2, 0.0),
        v(0.0, 0.0, 0.2),
        v(0.1, 0.1, -0.1),
    ] {
        let load = Load::couple(t);
        let rot = Rotation3::from_euler_angles(0.3, -0.2, 1.0);
        let sf = model.sensor_forces(&load, &rot).expect("finite");
        assert_eq!(sf.clipped, 0);
        let w = est
            .estimate_from_forces(&sf.forces, &rot, 0)
            .expect("finite");
        assert_vec_close("force", &w.force, &Vector3::zeros(), EXACT);
        assert_vec_close("torque", &w.torque, &t, EXACT);
        assert_eq!(w.line_point, None, "no force, no line of action");
        assert_eq!(
            w.contact_point,
            Vector3::zeros(),
            "the fixed contact point (centre of link 4)"
        );
    }
}

#[test]
fn quantized_counts_recover_the_load_within_the_stated_tolerance() {
    let m = module();
    let model = SensorModel::new(&m).with_noise_std(0.0);
    let est = WrenchEstimator::new(&m);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut worst = (0.0f64, 0.0f64, 0.0f64);
    for rot in orientations() {
        for load in known_loads() {
            let reading = model.synthesize(&load, &rot, 9, &mut rng).expect("finite");
            let w = est.estimate(&reading, &rot).expect("finite");
            assert_eq!(w.counter, 9);
            let (ef, et) = (
                (w.force - load.force).norm(),
                (w.torque - load.torque()).norm(),
            );
            let r_hat = w.line_point.expect("above threshold");
            let el = (r_hat - load.point).cross(&load.force).norm() / load.force.norm();
            worst = (worst.0.max(ef), worst.1.max(et), worst.2.max(el));
            assert!(ef < QUANT_FORCE, "force error {ef} for {load:?}");
            assert!(et < QUANT_TORQUE, "torque error {et} for {load:?}");
            assert!(el < QUANT_LINE, "line error {el} for {load:?}");
        }
    }
    println!(
        "quantized: worst force error {:.4} N, torque {:.5} N m, line {:.5} m",
        worst.0, worst.1, worst.2
    );
}

#[test]
fn numpy_oracle_inverse_mapping() {
    let m = module();
    let model = SensorModel::new(&m);
    let data: Value = serde_json::from_str(include_str!("data/oracle_link4.json")).expect("json");
    let vec3 = |x: &Value| {
        let a: Vec<f64> = serde_json::from_value(x.clone()).expect("3 numbers");
        v(a[0], a[1], a[2])
    };
    let cases = data["inverse"].as_array().expect("cases");
    assert!(cases.len() >= 20);
    for case in cases {
        let q: Vec<f64> = serde_json::from_value(case["quat_xyzw"].clone()).expect("quat");
        let rot =
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]))
                .to_rotation_matrix();
        let load = Load {
            force: vec3(&case["force"]),
            point: vec3(&case["point"]),
            couple: vec3(&case["couple"]),
        };
        let want: Vec<f64> = serde_json::from_value(case["sensor_forces"].clone()).expect("8");
        let got = model.ideal_forces(&load, &rot).expect("finite");
        for i in 0..8 {
            assert!(
                (got[i] - want[i]).abs() < EXACT,
                "sensor {i}: {} vs numpy {}",
                got[i],
                want[i]
            );
        }
    }
}

#[test]
fn numpy_oracle_forward_equations() {
    let m = module();
    let est = WrenchEstimator::new(&m);
    let data: Value = serde_json::from_str(include_str!("data/oracle_link4.json")).expect("json");
    let vec3 = |x: &Value| {
        let a: Vec<f64> = serde_json::from_value(x.clone()).expect("3 numbers");
        v(a[0], a[1], a[2])
    };
    for case in data["forward"].as_array().expect("cases") {
        let q: Vec<f64> = serde_json::from_value(case["quat_xyzw"].clone()).expect("quat");
        let rot =
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]))
                .to_rotation_matrix();
        let s: Vec<f64> = serde_json::from_value(case["sensor_forces"].clone()).expect("8");
        let s: [f64; 8] = s.try_into().expect("8");
        let w = est.estimate_from_forces(&s, &rot, 0).expect("finite");
        assert_vec_close(
            "F_res eq. (1)",
            &w.resultant_force,
            &vec3(&case["f_res"]),
            EXACT,
        );
        assert_vec_close(
            "tau_res eq. (2)",
            &w.resultant_torque,
            &vec3(&case["tau_res"]),
            EXACT,
        );
        assert_vec_close("F_sen eq. (3)", &w.force, &vec3(&case["force"]), EXACT);
        assert_vec_close("tau_p eq. (4)", &w.torque, &vec3(&case["torque"]), EXACT);
        let r_hat = w.line_point.expect("random loads are large");
        assert_vec_close("r_hat", &r_hat, &vec3(&case["r_hat_closest"]), EXACT);
        // Literal eq. (5) has the same direction; it differs in length only by the part of
        // tau_p along F_sen (zero for a single contact force).
        let eq5 = vec3(&case["r_hat_eq5"]);
        assert!((r_hat.normalize() - eq5.normalize()).norm() < 1e-9);
    }
}

#[test]
fn gravity_compensation_removes_the_cover_weight_in_any_orientation() {
    for com in [v(0.0, 0.0, 0.0), v(0.012, -0.004, 0.008)] {
        let m = module_with(|c| c.cover.com = com.into());
        let model = SensorModel::new(&m).with_noise_std(0.0);
        let est = WrenchEstimator::new(&m);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for rot in orientations() {
            let sf = model.sensor_forces(&Load::none(), &rot).expect("finite");
            let w = est
                .estimate_from_forces(&sf.forces, &rot, 0)
                .expect("finite");
            // The sensors do carry the weight (so the test can fail) ...
            assert!((w.resultant_force.norm() - 0.3 * 9.81).abs() < 1e-9);
            // ... and the compensated wrench is zero.
            assert_vec_close("force", &w.force, &Vector3::zeros(), EXACT);
            assert_vec_close("torque", &w.torque, &Vector3::zeros(), EXACT);
            assert_eq!(w.line_point, None);
            let reading = model
                .synthesize(&Load::none(), &rot, 0, &mut rng)
                .expect("finite");
            let w = est.estimate(&reading, &rot).expect("finite");
            assert!(w.force.norm() < QUANT_FORCE && w.torque.norm() < QUANT_TORQUE);
            // Compensating with the wrong orientation leaves the weight in: the input matters.
            let wrong = Rotation3::from_axis_angle(&Vector3::x_axis(), 1.0) * rot;
            let w = est
                .estimate_from_forces(&sf.forces, &wrong, 0)
                .expect("finite");
            assert!(w.force.norm() > 1.0);
        }
    }
}

#[test]
fn saturation_is_flagged_at_both_ends() {
    let m = module();
    let model = SensorModel::new(&m);
    let est = WrenchEstimator::new(&m);
    let rot = Rotation3::identity();
    let load = Load::force_at(v(0.0, 0.0, -40.0), v(0.09, 0.0, 0.05));
    let sf = model.sensor_forces(&load, &rot).expect("finite");
    assert_ne!(sf.clipped, 0, "40 N near one end must clip some sensors");
    let w = est
        .estimate_from_forces(&sf.forces, &rot, 0)
        .expect("finite");
    assert!(w.is_saturated());
    assert_eq!(
        w.saturated() & sf.clipped,
        sf.clipped,
        "every clipped sensor is flagged"
    );
    assert_ne!(w.saturated_high, 0);
    assert_ne!(w.saturated_low, 0);
    for i in 0..8 {
        let s = sf.forces[i];
        assert_eq!(
            w.saturated_high >> i & 1 == 1,
            s >= 19.5,
            "sensor {i} at {s} N"
        );
        assert_eq!(
            w.saturated_low >> i & 1 == 1,
            s <= 0.5,
            "sensor {i} at {s} N"
        );
    }
    // The measured force is then wrong (a lower bound), which is why it is flagged.
    assert!((w.force - load.force).norm() > 1.0);
    // Near the top but not clipped: flagged through the margin.
    let mut f = [10.0; 8];
    f[3] = 19.7;
    f[6] = 0.3;
    let w = est.estimate_from_forces(&f, &rot, 0).expect("finite");
    assert_eq!(w.saturated_high, 1 << 3);
    assert_eq!(w.saturated_low, 1 << 6);
    // Through counts: a count of 0 is a saturated-low sensor.
    let mut counts = model.counts(&[10.0; 8], &mut ChaCha8Rng::seed_from_u64(0));
    counts[1] = 0;
    counts[5] = 4095;
    let w = est
        .estimate(&Reading { counts, counter: 0 }, &rot)
        .expect("finite");
    assert_eq!(w.saturated_low, 1 << 1);
    assert_eq!(w.saturated_high, 1 << 5);
}

#[test]
fn tare_zeroes_a_calibration_bias_in_every_orientation() {
    let nominal = module();
    // The real sensors' zero points are off by a few counts (hysteresis, drift).
    let drift = [16.0, -12.0, 0.0, 20.0, -18.0, 8.0, 14.0, -20.0];
    let real = module_with(|c| {
        for (s, d) in c.sensors.iter_mut().zip(drift) {
            s.offset_counts += d;
        }
    });
    let model = SensorModel::new(&real).with_noise_std(0.01);
    let mut est = WrenchEstimator::new(&nominal);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let rest = Rotation3::from_euler_angles(0.2, -0.4, 0.9);

    let biased = est
        .estimate(
            &model
                .synthesize(&Load::none(), &rest, 0, &mut rng)
                .expect("finite"),
            &rest,
        )
        .expect("finite");
    assert!(
        biased.force.norm() > 0.05,
        "the bias is visible before tare: {:?}",
        biased.force
    );

    let mut tare = Tare::new(200);
    let mut offsets = None;
    for k in 0..200u32 {
        let reading = model
            .synthesize(&Load::none(), &rest, k as u8, &mut rng)
            .expect("finite");
        offsets = tare.push(&est, &reading, &rest).expect("finite");
        assert_eq!(offsets.is_some(), k == 199);
    }
    est.set_tare(&offsets.expect("200 readings"));
    for rot in orientations() {
        let mut sum_f = Vector3::zeros();
        let mut sum_t = Vector3::zeros();
        for k in 0..50u8 {
            let reading = model
                .synthesize(&Load::none(), &rot, k, &mut rng)
                .expect("finite");
            let w = est.estimate(&reading, &rot).expect("finite");
            sum_f += w.force;
            sum_t += w.torque;
        }
        let (f, t) = (sum_f / 50.0, sum_t / 50.0);
        assert!(f.norm() < QUANT_FORCE, "after tare, at rest: force {f:?}");
        assert!(t.norm() < QUANT_TORQUE, "after tare, at rest: torque {t:?}");
    }
    // A load after tare is measured.
    let load = Load::force_at(v(2.0, -3.0, 1.0), v(0.05, -0.05, 0.0));
    let w = est
        .estimate(
            &model.synthesize(&load, &rest, 0, &mut rng).expect("finite"),
            &rest,
        )
        .expect("finite");
    assert!((w.force - load.force).norm() < 0.1);
}

#[test]
fn contact_point_is_the_link_centre_unless_configured() {
    let load = Load::force_at(v(0.0, 0.0, -3.0), v(0.06, 0.0, 0.05));
    let rot = Rotation3::identity();
    let fixed = module_with(|c| c.contact.mode = ContactMode::Fixed);
    let forces = SensorModel::new(&fixed)
        .sensor_forces(&load, &rot)
        .expect("finite")
        .forces;
    let w = WrenchEstimator::new(&fixed)
        .estimate_from_forces(&forces, &rot, 0)
        .expect("finite");
    assert_eq!(w.contact_point, Vector3::zeros());
    assert!(!w.contact_point_resolved);
    // eq. (7) is computed in every mode (the cover's shape is in the file)
    assert_vec_close(
        "cover point",
        &w.cover_point.expect("resolved"),
        &v(0.06, 0.0, 0.05),
        EXACT,
    );

    let elsewhere = module_with(|c| {
        c.contact.mode = ContactMode::Fixed;
        c.contact.point = [0.05, 0.0, 0.0];
    });
    let w = WrenchEstimator::new(&elsewhere)
        .estimate_from_forces(&forces, &rot, 0)
        .expect("finite");
    assert_eq!(w.contact_point, v(0.05, 0.0, 0.0));

    let line = module_with(|c| c.contact.mode = ContactMode::LinePoint);
    let w = WrenchEstimator::new(&line)
        .estimate_from_forces(&forces, &rot, 0)
        .expect("finite");
    assert_vec_close("line point", &w.contact_point, &v(0.06, 0.0, 0.0), EXACT);
    // Below the line threshold the line mode falls back to the fixed point.
    let tiny = SensorModel::new(&line)
        .sensor_forces(
            &Load::force_at(v(0.0, 0.0, -0.05), v(0.06, 0.0, 0.05)),
            &rot,
        )
        .expect("finite")
        .forces;
    let w = WrenchEstimator::new(&line)
        .estimate_from_forces(&tiny, &rot, 0)
        .expect("finite");
    assert_eq!(w.line_point, None);
    assert_eq!(w.contact_point, Vector3::zeros());

    // the committed file's mode: eq. (7) where resolved, the fixed point below its force
    let cover = module();
    assert_eq!(cover.contact_mode(), ContactMode::Cover);
    let w = WrenchEstimator::new(&cover)
        .estimate_from_forces(&forces, &rot, 0)
        .expect("finite");
    assert!(w.contact_point_resolved);
    assert_vec_close("eq. (7)", &w.contact_point, &v(0.06, 0.0, 0.05), EXACT);
    let w = WrenchEstimator::new(&cover)
        .estimate_from_forces(&tiny, &rot, 0)
        .expect("finite");
    assert!(!w.contact_point_resolved && w.cover_point.is_none());
    assert_eq!(w.contact_point, Vector3::zeros());
}

#[test]
fn non_finite_input_is_refused() {
    let m = module();
    let est = WrenchEstimator::new(&m);
    let mut bad = *Rotation3::<f64>::identity().matrix();
    bad[(1, 2)] = f64::NAN;
    let bad = Rotation3::from_matrix_unchecked(bad);
    let reading = Reading::default();
    assert_eq!(
        est.estimate(&reading, &bad),
        Err(WrenchError::NonFiniteOrientation)
    );
    let mut f = [10.0; 8];
    f[4] = f64::INFINITY;
    assert_eq!(
        est.estimate_from_forces(&f, &Rotation3::identity(), 0),
        Err(WrenchError::NonFiniteForce(4))
    );
    let model = SensorModel::new(&m);
    let load = Load::force_at(v(f64::NAN, 0.0, 0.0), Vector3::zeros());
    assert_eq!(
        model.sensor_forces(&load, &Rotation3::identity()),
        Err(WrenchError::NonFiniteLoad)
    );
    let mut tare = Tare::new(1);
    assert_eq!(
        tare.push(&est, &reading, &bad),
        Err(WrenchError::NonFiniteOrientation)
    );
}

#[test]
fn world_frame_helpers() {
    let m = module_with(|c| c.contact.mode = ContactMode::Fixed);
    let rot = Rotation3::from_euler_angles(0.1, 0.5, -0.7);
    let load = Load::force_at(v(1.0, 2.0, -3.0), v(0.04, 0.05, -0.01));
    let forces = SensorModel::new(&m)
        .sensor_forces(&load, &rot)
        .expect("finite")
        .forces;
    let w = WrenchEstimator::new(&m)
        .estimate_from_forces(&forces, &rot, 0)
        .expect("finite");
    let r = w.rotated(&rot);
    assert_vec_close("rotated force", &r.force, &(rot * load.force), EXACT);
    assert_vec_close("rotated torque", &r.torque, &(rot * load.torque()), EXACT);
    let pose = Isometry3::from_parts(
        Translation3::new(1.0, -2.0, 0.5),
        UnitQuaternion::from_rotation_matrix(&rot),
    );
    let world = w.to_world(&pose);
    assert_vec_close(
        "contact point in world",
        &world.contact_point,
        &v(1.0, -2.0, 0.5),
        EXACT,
    );
    let lp = world.line_point.expect("above threshold");
    let p_world = pose * nalgebra::Point3::from(load.point);
    // the point on the cover (eq. (7)) is moved like every point
    let cp = pose * nalgebra::Point3::from(w.cover_point.expect("resolved"));
    assert_vec_close(
        "cover point in world",
        &world.cover_point.expect("resolved"),
        &cp.coords,
        1e-12,
    );
    let off = (lp - p_world.coords).cross(&world.force).norm() / world.force.norm();
    assert!(
        off < EXACT,
        "world line point off the world line by {off:e}"
    );
    // Torque about the application point vanishes for a single force.
    assert_vec_close(
        "torque about point",
        &w.torque_about(&load.point),
        &Vector3::zeros(),
        EXACT,
    );
}
