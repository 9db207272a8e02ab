//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

use nalgebra::{Rotation3, Vector3};
use touchplan_tactile::{Module, ModuleConfig};

/// `config/tactile/link4.toml`.
pub fn config_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config/tactile/link4.toml")
}

/// The committed module file, as text.
pub fn config_text() -> String {
    std::fs::read_to_string(config_path()).expect("config/tactile/link4.toml is readable")
}

/// The committed module.
pub fn module() -> Module {
    Module::load(&config_path()).expect("link4.toml is valid")
}

/// The committed module with a changed configuration.
pub fn module_with(edit: impl FnOnce(&mut ModuleConfig)) -> Module {
    let mut cfg = ModuleConfig::read(&config_path()).expect("link4.toml parses");
    edit(&mut cfg);
    Module::from_config(cfg, "edited").expect("edited config is valid")
}

/// Orientations of the module frame in the world: level, upside down, link vertical both
/// ways, on its side, and a few oblique ones.
pub fn orientations() -> Vec<Rotation3<f64>> {
    let r = |axis: Vector3<f64>, deg: f64| {
        Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), deg.to_radians())
    };
    vec![
        Rotation3::identity(),
        r(Vector3::x(), 180.0),
        r(Vector3::y(), 90.0),
        r(Vector3::y(), -90.0),
        r(Vector3::x(), 90.0),
        r(Vector3::new(1.0, 2.0, 3.0), 37.0),
        r(Vector3::new(-2.0, 0.5, 1.0), 121.0),
    ]
}

pub fn assert_vec_close(what: &str, got: &Vector3<f64>, want: &Vector3<f64>, tol: f64) {
    let err = (got - want).norm();
    assert!(
        err <= tol,
        "{what}: got {got:?}, want {want:?}, error {err:e} > {tol:e}"
    );
}
