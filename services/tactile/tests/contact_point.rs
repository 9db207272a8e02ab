//! Eq. (7) through the whole measurement path: a single point load anywhere on the cover ->
//! the simulator's sensor model (minimum-norm sensor forces on top of the preload, Gaussian
//! noise of `sensor.noise_std_n` = 0.01 N per sensor as in config/tactile/link4.toml, 12-bit ADC
//! quantization, ~0.0056 N per count) -> CAN frames -> decoder -> wrench (eqs. (1)-(5)) -> the
//! point on the cover (eq. (7)). The point is within 5 mm of the load's point for every load on
//! the cover's area (side and end caps) pressing along or up to 30 degrees off the inward
//! normal with 2-5.5 N (the range the module measures unsaturated everywhere, ~6 N); loads the module cannot resolve are flagged.

mod common;

use common::{module, module_with};
use nalgebra::{Rotation3, Vector3};
use rand::SeedableRng;
use touchplan_tactile::contact_point::CoverGeometry;
use touchplan_tactile::{Decoder, Load, Module, SensorModel, Wrench, WrenchEstimator};

fn measure(
    m: &Module,
    model: &SensorModel,
    load: &Load,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> Wrench {
    let rot = Rotation3::from_euler_angles(0.3, -0.6, 1.1);
    let reading = model.synthesize(load, &rot, 0, rng).expect("finite load");
    let frames = m.wire_format().encode_reading(&reading).expect("encodes");
    let mut decoder = Decoder::new(m.wire_format());
    decoder.push(&frames[0]).expect("frame A");
    let reading = decoder
        .push(&frames[1])
        .expect("frame B")
        .expect("complete");
    WrenchEstimator::new(m)
        .estimate(&reading, &rot)
        .expect("finite")
}

/// Points on the cover's surface with their inward normals: the side in 25 x 24 (to 5 mm from
/// the ends: closer, the noise can move the axis past the end, and the point is flagged) and both
/// caps on rings.
fn surface(radius: f64, half_length: f64) -> Vec<(Vector3<f64>, Vector3<f64>)> {
    let mut out = Vec::new();
    for i in 0..25 {
        let x = -half_length * 0.95 + 1.9 * half_length * f64::from(i) / 24.0;
        for j in 0..24 {
            let phi = std::f64::consts::TAU * f64::from(j) / 24.0;
            let (c, s) = (phi.cos(), phi.sin());
            out.push((
                Vector3::new(x, radius * c, radius * s),
                -Vector3::new(0.0, c, s),
            ));
        }
    }
    for sign in [-1.0, 1.0] {
        for rho in [0.0, 0.4, 0.8] {
            for j in 0..8 {
                let phi = std::f64::consts::TAU * f64::from(j) / 8.0;
                let p = Vector3::new(
                    sign * half_length,
                    rho * radius * phi.cos(),
                    rho * radius * phi.sin(),
                );
                out.push((p, Vector3::new(-sign, 0.0, 0.0)));
            }
        }
    }
    out
}

/// A unit vector `angle` off `n`, tilted towards a direction perpendicular to it.
fn tilted(n: &Vector3<f64>, angle: f64, k: usize) -> Vector3<f64> {
    let a = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = n.cross(&a).normalize();
    let v = n.cross(&u);
    let phi = k as f64 * 2.1;
    (n * angle.cos() + (u * phi.cos() + v * phi.sin()) * angle.sin()).normalize()
}

#[test]
fn single_point_loads_over_the_cover_are_located_within_5_mm() {
    let m = module();
    let Some(&CoverGeometry::Cylinder {
        radius,
        half_length,
    }) = m.cover_geometry()
    else {
        panic!("link4.toml describes a cylindrical cover");
    };
    let model = SensorModel::new(&m);
    assert_eq!(m.noise_std(), 0.01, "the noise stated in the docs");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut errors = Vec::new();
    let mut k = 0;
    for (p, n_in) in surface(radius, half_length) {
        for (magnitude, angle) in [(2.0, 0.0), (4.0, 0.3), (5.5, 0.0), (3.0, 0.52)] {
            k += 1;
            let d = tilted(&n_in, angle, k);
            let load = Load::force_at(d * magnitude, p);
            let w = measure(&m, &model, &load, &mut rng);
            assert!(!w.is_saturated(), "{magnitude} N at {p:?} saturates");
            let got = w.cover_point.unwrap_or_else(|| {
                panic!("{magnitude} N at {p:?}, {angle} rad off the normal: not resolved")
            });
            assert!(w.contact_point_resolved);
            errors.push((got - p).norm());
        }
    }
    errors.sort_by(f64::total_cmp);
    let worst = errors[errors.len() - 1];
    let p95 = errors[errors.len() * 95 / 100];
    println!(
        "eq. (7), {} loads, noise 0.01 N per sensor + 12-bit quantization: median {:.3} mm, p95 {:.3} mm, worst {:.3} mm",
        errors.len(),
        errors[errors.len() / 2] * 1e3,
        p95 * 1e3,
        worst * 1e3
    );
    assert!(worst <= 0.005, "worst error {worst} m");
}

#[test]
fn loads_the_module_cannot_resolve_are_flagged() {
    let m = module();
    let model = SensorModel::new(&m);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let p = Vector3::new(0.03, 0.0, 0.05);
    let down = Vector3::new(0.0, 0.0, -1.0);
    let cases: [(&str, Load); 5] = [
        (
            "0.5 N: below min_point_force_n",
            Load::force_at(down * 0.5, p),
        ),
        (
            "a couple besides the force",
            Load {
                couple: Vector3::new(0.0, 0.0, 0.2),
                ..Load::force_at(down * 4.0, p)
            },
        ),
        (
            "two contacts: 4 N down at one end, 4 N sideways at the other",
            {
                let (pa, fa) = (Vector3::new(0.08, 0.0, 0.05), down * 4.0);
                let (pb, fb) = (Vector3::new(-0.08, 0.05, 0.0), Vector3::new(0.0, -4.0, 0.0));
                Load {
                    force: fa + fb,
                    point: Vector3::zeros(),
                    couple: pa.cross(&fa) + pb.cross(&fb),
                }
            },
        ),
        ("grazing: 75 degrees off the normal", {
            let a = 75f64.to_radians();
            Load::force_at(Vector3::new(a.sin(), 0.0, -a.cos()) * 5.0, p)
        }),
        ("30 N: sensors saturate", Load::force_at(down * 30.0, p)),
    ];
    for (what, load) in cases {
        let w = measure(&m, &model, &load, &mut rng);
        assert!(
            w.cover_point.is_none(),
            "{what}: resolved to {:?}",
            w.cover_point
        );
        assert!(!w.contact_point_resolved, "{what}");
        assert_eq!(
            w.contact_point,
            Vector3::zeros(),
            "{what}: the fixed point instead"
        );
    }
}

#[test]
fn a_cover_mode_without_a_shape_is_refused() {
    let cfg = |edit: &dyn Fn(&mut touchplan_tactile::ModuleConfig)| {
        let text = std::fs::read_to_string(common::config_path()).expect("file");
        let mut c =
            touchplan_tactile::ModuleConfig::from_toml_str(&text, "link4.toml").expect("parses");
        edit(&mut c);
        Module::from_config(c, "link4.toml")
            .map(|_| ())
            .map_err(|e| e.to_string())
    };
    let e = cfg(&|c| c.cover.shape = touchplan_tactile::config::CoverShapeKind::None)
        .expect_err("refused");
    assert!(
        e.contains("link4.toml") && e.contains("contact.mode"),
        "{e}"
    );
    let e = cfg(&|c| c.cover.radius_m = None).expect_err("refused");
    assert!(e.contains("cover.radius_m"), "{e}");
    let e = cfg(&|c| c.contact.max_normal_angle_deg = 95.0).expect_err("refused");
    assert!(e.contains("contact.max_normal_angle_deg"), "{e}");
    let _ = module_with(|_| {});
}
