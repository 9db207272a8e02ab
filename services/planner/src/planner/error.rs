//! [`PlannerError`]: why a planner could not be built from a chain and a config.

use crate::costs::CostError;
use crate::trajectory::TrajectoryError;

/// Why a planner could not be built from a chain and a config.
#[derive(Debug, thiserror::Error)]
pub enum PlannerError {
    /// A name in the config is not in the model.
    #[error("{key}: {what} {name:?} is not in the robot model")]
    UnknownName {
        /// Dotted config key.
        key: String,
        /// "joint" or "link".
        what: &'static str,
        /// The name.
        name: String,
    },
    /// The config's ranges are invalid.
    #[error("{0}: {1}")]
    Invalid(String, String),
    /// Too many collision bodies/obstacles.
    #[error(transparent)]
    Cost(#[from] CostError),
    /// The configured trajectory was refused.
    #[error("trajectory: {0}")]
    Trajectory(#[from] TrajectoryError),
}
