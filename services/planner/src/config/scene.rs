//! The secondary costs and what they see: `[costs]` (robot bodies, joint-limit cost) and
//! `[scene]` (known obstacles).

use serde::Deserialize;

use crate::costs::JointLimitKind;

/// A robot collision body in `[[costs.bodies]]`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyConfig {
    /// Link (frame) name.
    pub link: String,
    /// Segment start in the link frame, m.
    pub a: [f64; 3],
    /// Segment end (omit for a sphere at `a`), m.
    #[serde(default)]
    pub b: Option<[f64; 3]>,
    /// Radius, m.
    pub radius: f64,
}

/// Joint-limit cost kind in the config file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointLimitMode {
    /// Liegeois' distance to mid-range.
    MidRange,
    /// Barrier growing at the limits.
    Barrier,
}

impl From<JointLimitMode> for JointLimitKind {
    fn from(m: JointLimitMode) -> Self {
        match m {
            JointLimitMode::MidRange => JointLimitKind::MidRange,
            JointLimitMode::Barrier => JointLimitKind::Barrier,
        }
    }
}

/// `[costs]`: eq. (9).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CostsConfig {
    /// `eps_lim`.
    pub epsilon_lim: f64,
    /// Joint-limit cost.
    pub joint_limit: JointLimitMode,
    /// `eps_coll`.
    pub epsilon_coll: f64,
    /// Activation distance `d_act` of the collision cost, m.
    pub activation_distance: f64,
    /// Robot collision bodies (capsules/spheres on links).
    pub bodies: Vec<BodyConfig>,
}

impl Default for CostsConfig {
    fn default() -> Self {
        Self {
            epsilon_lim: 1.0,
            joint_limit: JointLimitMode::MidRange,
            epsilon_coll: 1.0,
            activation_distance: 0.1,
            bodies: Vec::new(),
        }
    }
}

/// A sphere obstacle in `[[scene.spheres]]`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereConfig {
    /// Centre (world frame), m.
    pub center: [f64; 3],
    /// Radius, m.
    pub radius: f64,
}

/// A capsule obstacle in `[[scene.capsules]]`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CapsuleConfig {
    /// Segment start (world frame), m.
    pub a: [f64; 3],
    /// Segment end, m.
    pub b: [f64; 3],
    /// Radius, m.
    pub radius: f64,
}

/// `[scene]`: known obstacles for the collision cost.
#[derive(Clone, Debug, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SceneConfig {
    /// Spheres.
    pub spheres: Vec<SphereConfig>,
    /// Capsules.
    pub capsules: Vec<CapsuleConfig>,
}
