//! The module file: the arrangement restrains all 6 DOF (rank, condition number against the
//! numpy oracle), the preload is self-equilibrated, and bad files fail naming file/key/reason.

mod common;

use common::{config_path, config_text, module};
use nalgebra::Vector3;
use serde_json::Value;
use touchplan_tactile::{ConfigError, Module};

#[test]
fn arrangement_has_full_rank_and_matches_the_oracle() {
    let m = module();
    let data: Value = serde_json::from_str(include_str!("data/oracle_link4.json")).expect("json");
    let want: Vec<f64> = serde_json::from_value(data["singular_values"].clone()).expect("6");
    let sv = m.singular_values();
    for i in 0..6 {
        assert!(
            (sv[i] - want[i]).abs() < 1e-9,
            "singular value {i}: {} vs numpy {}",
            sv[i],
            want[i]
        );
    }
    assert!(sv[5] > 0.05, "rank 6 with margin");
    let cond = m.condition_number();
    let scaled = m.scaled_condition_number(0.1);
    assert!((cond - data["condition_number"].as_f64().expect("f64")).abs() < 1e-9);
    assert!((scaled - data["scaled_condition_number_0p1m"].as_f64().expect("f64")).abs() < 1e-9);
    println!("link4: singular values {:?}", sv.as_slice());
    println!("link4: condition number {cond:.3} (raw), {scaled:.3} (torques per 0.1 m)");
    // A A^+ = I (full row rank).
    let id = m.wrench_map() * m.wrench_map_pinv();
    assert!((id - nalgebra::SMatrix::<f64, 6, 6>::identity()).norm() < 1e-12);
}

#[test]
fn preload_is_positive_and_self_equilibrated() {
    let m = module();
    assert!(m.preload().iter().all(|&p| p > 0.0 && p < m.range()));
    let w = m.wrench_map() * m.preload();
    assert!(w.norm() < 1e-12, "preload leaves a wrench {w:?}");
    // Force closure: with the preload, every unit wrench direction is reachable keeping all
    // sensors inside 0..range for a load of a few newtons.
    for k in 0..6 {
        let mut e = nalgebra::SVector::<f64, 6>::zeros();
        e[k] = if k < 3 { 5.0 } else { 0.25 };
        let s = m.preload() + m.wrench_map_pinv() * e;
        assert!(
            s.iter().all(|&x| x > 0.0 && x < m.range()),
            "axis {k}: {s:?}"
        );
    }
}

#[test]
fn sensors_sit_inside_the_cover_and_axes_are_unit() {
    let m = module();
    for (r, n) in m.positions().iter().zip(m.axes()) {
        assert!(r.x.abs() <= 0.1 && r.y.abs() <= 0.05 && r.z.abs() <= 0.05);
        assert!((n.norm() - 1.0).abs() < 1e-15);
    }
    assert_eq!(m.config().frame, "tactile_link4");
    assert_eq!(m.wire_format().ids(), [0x310, 0x311]);
    assert_eq!(m.max_count(), 4095);
    assert_eq!(*m.contact_point(), Vector3::zeros());
    assert_eq!(m.max_age(), std::time::Duration::from_millis(12));
}

fn load_edited(from: &str, to: &str) -> ConfigError {
    let text = config_text();
    assert!(text.contains(from), "test edit: {from:?} not in link4.toml");
    let edited = text.replacen(from, to, 1);
    Module::from_toml_str(&edited, "link4-edited.toml").expect_err("edited file must be refused")
}

fn assert_names(e: &ConfigError, key: &str, reason_part: &str) {
    let msg = e.to_string();
    match e {
        ConfigError::Invalid {
            file,
            key: k,
            reason,
        } => {
            assert_eq!(file, "link4-edited.toml", "{msg}");
            assert_eq!(k, key, "{msg}");
            assert!(
                reason.contains(reason_part),
                "reason {reason:?} lacks {reason_part:?}"
            );
        }
        other => panic!("expected Invalid, got {other:?}"),
    }
    assert!(
        msg.contains("link4-edited.toml") && msg.contains(key),
        "{msg}"
    );
}

#[test]
fn unknown_key_is_named() {
    let e = load_edited("mass_kg = 0.3", "mass_kg = 0.3\ncolour = \"black\"");
    assert_names(&e, "cover.colour", "unknown field `colour`");
}

#[test]
fn wrong_type_is_named_with_its_line() {
    let e = load_edited("range_n = 20.0", "range_n = \"twenty\"");
    assert_names(&e, "sensor.range_n", "line");
}

#[test]
fn missing_key_is_named() {
    let e = load_edited("bits = 12\n", "");
    assert_names(&e, "adc", "missing field `bits`");
}

#[test]
fn non_unit_axis() {
    let e = load_edited(
        "axis = [-0.7071067811865476, 0.0, 0.7071067811865476]",
        "axis = [-0.7, 0.0, 0.7]",
    );
    assert_names(&e, "sensors[1].axis", "unit vector");
}

#[test]
fn rank_deficient_arrangement() {
    // All eight axes along -z: nothing restrains x, y or the rotation about z.
    let text = config_text();
    let mut edited = String::new();
    for line in text.lines() {
        if line.starts_with("axis = ") {
            edited.push_str("axis = [0.0, 0.0, -1.0]\n");
        } else {
            edited.push_str(line);
            edited.push('\n');
        }
    }
    let e = Module::from_toml_str(&edited, "link4-edited.toml").expect_err("rank 3");
    assert_names(&e, "sensors", "restrain only 3 of 6");
}

#[test]
fn preload_not_equilibrated() {
    let e = load_edited("preload_n = 10.0", "preload_n = 12.0");
    assert_names(&e, "sensors.preload_n", "not self-equilibrated");
}

#[test]
fn preload_outside_the_range() {
    let e = load_edited("preload_n = 10.0", "preload_n = 25.0");
    assert_names(&e, "sensors[0].preload_n", "unsaturated band");
}

#[test]
fn wrong_sensor_count() {
    let text = config_text();
    let cut = text.rfind("[[sensors]]").expect("sensor entries");
    let e = Module::from_toml_str(&text[..cut], "link4-edited.toml").expect_err("7 sensors");
    assert_names(&e, "sensors", "has 7 entries");
}

#[test]
fn calibration_must_fit_the_adc() {
    let e = load_edited("offset_counts = 204.0", "offset_counts = 900.0");
    assert_names(&e, "sensors[0].gain_n_per_count", "beyond the ADC");
    let e = load_edited("gain_n_per_count = 0.005540", "gain_n_per_count = 0.05540");
    assert_names(&e, "sensors[0].gain_n_per_count", "off the nominal");
    let e = load_edited("bits = 12", "bits = 16");
    assert_names(&e, "adc.bits", "1..=12");
}

#[test]
fn can_parameters() {
    let e = load_edited("ids = [0x310, 0x311]", "ids = [0x310, 0x310]");
    assert_names(&e, "can.ids", "must differ");
    let e = load_edited("ids = [0x310, 0x311]", "ids = [0x310, 0x1311]");
    assert_names(&e, "can.ids", "11-bit");
    let e = load_edited("max_age_ms = 12.0", "max_age_ms = 2.0");
    assert_names(&e, "can.max_age_ms", "stale");
    let e = load_edited("cycle_ms = 4.0", "cycle_ms = -4.0");
    assert_names(&e, "can.cycle_ms", "> 0");
}

#[test]
fn non_finite_values_are_refused() {
    let e = load_edited("com = [0.0, 0.0, 0.0]", "com = [0.0, nan, 0.0]");
    assert_names(&e, "cover.com", "non-finite");
    let e = load_edited("mass_kg = 0.3", "mass_kg = -0.3");
    assert_names(&e, "cover.mass_kg", ">= 0");
}

#[test]
fn missing_file_names_the_file() {
    let path = config_path().with_file_name("no-such-module.toml");
    let e = Module::load(&path).expect_err("no file");
    assert!(matches!(e, ConfigError::Read { .. }));
    assert!(e.to_string().contains("no-such-module.toml"), "{e}");
}
