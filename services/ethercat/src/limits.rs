//! The joint limits of the drives: each drive of the drive table matched to a joint of the
//! robot model (URDF), in bus order.

use std::path::Path;
use touchplan_drive::DriveConfig;
use touchplan_drive::error::{ConfigError, invalid};

/// The limits of one joint, from the robot model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower position limit (m or rad).
    pub lower: f64,
    /// Upper position limit (m or rad).
    pub upper: f64,
    /// Velocity limit (m/s or rad/s), > 0.
    pub max_velocity: f64,
}

/// Matches drives to the chain's joints; the limits in drive (bus) order.
pub fn limits_for(
    drives_file: &Path,
    drives: &[DriveConfig],
    chain: &touchplan_kinematics::Chain,
) -> Result<Vec<JointLimits>, ConfigError> {
    if drives.len() != chain.dof() {
        return Err(invalid(
            drives_file,
            "drive",
            format!(
                "{} drives for a chain of {} joints: every joint needs exactly one drive",
                drives.len(),
                chain.dof()
            ),
        ));
    }
    let mut out = Vec::with_capacity(drives.len());
    for (i, d) in drives.iter().enumerate() {
        let Some(j) = chain.joint_index(&d.joint) else {
            return Err(invalid(
                drives_file,
                format!("drive[{i}].joint"),
                format!("{:?} is not an actuated joint of the robot model", d.joint),
            ));
        };
        let joint = &chain.joints()[j];
        let (lower, upper) = if joint.lower.is_finite() && joint.upper.is_finite() {
            (joint.lower, joint.upper)
        } else {
            (f64::NEG_INFINITY, f64::INFINITY)
        };
        if !(joint.max_velocity.is_finite() && joint.max_velocity > 0.0) {
            return Err(invalid(
                drives_file,
                format!("drive[{i}].joint"),
                format!(
                    "joint {:?} has no positive velocity limit in the robot model",
                    d.joint
                ),
            ));
        }
        out.push(JointLimits {
            lower,
            upper,
            max_velocity: joint.max_velocity,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::EthercatConfig;
    use std::path::PathBuf;

    fn root() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
    }

    #[test]
    fn drives_must_match_the_chain() {
        let cfg = EthercatConfig::load_with_base(root().join("config/ethercat/sim.toml"), root())
            .expect("cfg");
        let chain =
            touchplan_kinematics::Chain::from_urdf_file(&cfg.robot.urdf, "base_link", "tool0")
                .expect("chain");
        let mut drives = cfg.drives.clone();
        drives[4].joint = "tactile_joint4".into();
        let e = limits_for(Path::new("d.toml"), &drives, &chain)
            .expect_err("fixed joint")
            .to_string();
        assert!(e.contains("drive[4].joint"), "{e}");
        let e = limits_for(Path::new("d.toml"), &drives[..8], &chain)
            .expect_err("too few")
            .to_string();
        assert!(e.contains("8 drives"), "{e}");
    }
}
