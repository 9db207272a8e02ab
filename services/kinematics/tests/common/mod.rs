//! Shared helpers of the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use rand::Rng;
use touchplan_kinematics::{Chain, JointVector};

pub fn crate_path(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

pub fn default_model() -> Chain {
    Chain::from_urdf_file(
        &crate_path("../../config/robot/crops9.urdf"),
        "base_link",
        "tool0",
    )
    .expect("default model loads")
}

pub fn arm7() -> Chain {
    Chain::from_urdf_file(&crate_path("tests/oracle/arm7.urdf"), "world", "ee_link")
        .expect("arm7 loads")
}

/// Random configuration within the limits (unbounded joints in [-pi, pi]).
pub fn random_q(chain: &Chain, rng: &mut impl Rng) -> JointVector {
    let mut q = JointVector::zeros();
    for (i, j) in chain.joints().iter().enumerate() {
        let (lo, hi) = if j.is_bounded() {
            (j.lower, j.upper)
        } else {
            (-std::f64::consts::PI, std::f64::consts::PI)
        };
        q[i] = rng.random_range(lo..=hi);
    }
    q
}
