//! Where the planner goes and how fast: `[trajectory]`, `[goal]`, `[[contacts]]`, `[safety]`.

use serde::Deserialize;

/// `[trajectory]`: task-space path and timing.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrajectoryConfig {
    /// Peak speed along a segment, m/s.
    pub max_speed: f64,
    /// Peak acceleration along a segment, m/s^2.
    pub max_accel: f64,
    /// Waypoints (world frame) to follow after start; empty = hold the start position.
    pub waypoints: Vec<[f64; 3]>,
    /// Optional explicit duration per waypoint, s (empty = from the limits).
    pub durations: Vec<f64>,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        Self {
            max_speed: 0.1,
            max_accel: 0.5,
            waypoints: Vec::new(),
            durations: Vec::new(),
        }
    }
}

/// `[goal]`: what a task-space goal may ask (a goal is refused whole otherwise, with its reason
/// in `planner/status`).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GoalConfig {
    /// Lower corner of the workspace box, world frame (m); default: the chain's reach around
    /// the base, with z >= 0 (the mounting plane).
    pub workspace_min: Option<[f64; 3]>,
    /// Upper corner of the workspace box, world frame (m); default: the chain's reach.
    pub workspace_max: Option<[f64; 3]>,
    /// How close a way-point or the straight path to it may come to the robot's fixed collision
    /// geometry (the URDF `<collision>` of the links before the first joint), m.
    pub clearance: f64,
}

impl Default for GoalConfig {
    fn default() -> Self {
        Self {
            workspace_min: None,
            workspace_max: None,
            clearance: 0.02,
        }
    }
}

/// A contact slot in `[[contacts]]`: one controller instance per contact link.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSlotConfig {
    /// Link (frame) carrying the tactile module.
    pub link: String,
    /// Contact point `r_p` in that frame, m (the paper: the centre of link 4).
    #[serde(default)]
    pub point: [f64; 3],
    /// Take the contact point the tactile module reports each cycle (eq. (7) on the cover where
    /// it resolves it, else the module's fixed point) instead of `point`.
    #[serde(default)]
    pub point_from_sensor: bool,
}

/// `[safety]`: output guards.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Scale the whole commanded joint velocity to the model's joint velocity limits (keeps the
    /// direction).
    pub scale_to_velocity_limits: bool,
    /// Largest accepted `dt`, s; a larger or non-positive `dt` commands zero velocity.
    pub max_dt: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            scale_to_velocity_limits: true,
            max_dt: 0.05,
        }
    }
}
