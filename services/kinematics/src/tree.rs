//! The chain's frames as the URDF's tree of parent -> child transforms (one per URDF joint,
//! moving or fixed), for viewers that place each link by its joint's transform from the
//! parent link (ROS-style `/tf`, Foxglove's 3D panel with the URDF loaded): for a joint vector,
//! the transform of each joint is `inverse(world pose of the parent) * world pose of the child`,
//! from one forward kinematics ([`Chain::forward`]).
//!
//! Only joints whose parent and child the chain knows ([`Chain::link`]: the links on the path
//! and their fixed children) are in the tree; at `q = 0` each transform is the joint's URDF
//! origin. Used by the recorder and the live view, off every real-time path (it allocates).

use std::path::Path;

use nalgebra::Isometry3;

use crate::{Chain, JointVector, LinkFrames, LinkRef, ModelError};

/// One URDF joint of the tree: `parent` -> `child`.
#[derive(Clone, Debug)]
pub struct FrameEdge {
    /// The parent link's name.
    pub parent: String,
    /// The child link's name.
    pub child: String,
    /// The URDF joint's name.
    pub joint: String,
    parent_ref: LinkRef,
    child_ref: LinkRef,
}

/// The parent -> child transforms of a chain (see the module documentation).
#[derive(Clone, Debug)]
pub struct FrameTree {
    edges: Vec<FrameEdge>,
}

impl FrameTree {
    /// The tree of `chain` from the URDF file it was loaded from.
    ///
    /// # Errors
    /// [`ModelError::Parse`] naming the file.
    pub fn from_urdf_file(path: &Path, chain: &Chain) -> Result<Self, ModelError> {
        let robot = urdf_rs::read_file(path).map_err(|source| ModelError::Parse {
            file: path.display().to_string(),
            source,
        })?;
        Ok(Self::build(&robot, chain))
    }

    /// The tree of `chain` from URDF text.
    ///
    /// # Errors
    /// [`ModelError::Parse`] naming the source `<string>`.
    pub fn from_urdf_str(xml: &str, chain: &Chain) -> Result<Self, ModelError> {
        let robot = urdf_rs::read_from_string(xml).map_err(|source| ModelError::Parse {
            file: "<string>".to_owned(),
            source,
        })?;
        Ok(Self::build(&robot, chain))
    }

    fn build(robot: &urdf_rs::Robot, chain: &Chain) -> Self {
        let edges = robot
            .joints
            .iter()
            .filter_map(|j| {
                let parent_ref = chain.link(&j.parent.link)?;
                let child_ref = chain.link(&j.child.link)?;
                Some(FrameEdge {
                    parent: j.parent.link.clone(),
                    child: j.child.link.clone(),
                    joint: j.name.clone(),
                    parent_ref,
                    child_ref,
                })
            })
            .collect();
        Self { edges }
    }

    /// The joints of the tree, in URDF order.
    pub fn edges(&self) -> &[FrameEdge] {
        &self.edges
    }

    /// Each edge with the pose of its child in its parent's frame for `frames`.
    pub fn transforms<'a>(
        &'a self,
        frames: &'a LinkFrames,
    ) -> impl Iterator<Item = (&'a FrameEdge, Isometry3<f64>)> + 'a {
        self.edges.iter().map(move |e| {
            let parent = frames.isometry(&e.parent_ref);
            let child = frames.isometry(&e.child_ref);
            (e, parent.inv_mul(&child))
        })
    }
}

impl Chain {
    /// The joint vector of `positions` (one per actuated joint, in chain order), or `None` when
    /// the count is not [`dof`](Self::dof) or a value is not finite: what a viewer or recorder
    /// checks before forward kinematics of data from outside.
    pub fn joint_vector(&self, positions: &[f64]) -> Option<JointVector> {
        if positions.len() != self.dof || positions.iter().any(|p| !p.is_finite()) {
            return None;
        }
        let mut q = JointVector::zeros();
        q.as_mut_slice()[..self.dof].copy_from_slice(positions);
        Some(q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    const XML: &str = r#"<robot name="r">
      <link name="base"/><link name="l1"/><link name="l2"/><link name="tip"/><link name="off"/>
      <joint name="j1" type="revolute">
        <parent link="base"/><child link="l1"/><origin xyz="0 0 0.5" rpy="0 0 0.3"/>
        <axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="2"/>
      </joint>
      <joint name="j2" type="prismatic">
        <parent link="l1"/><child link="l2"/><origin xyz="0.2 0 0" rpy="0.1 0 0"/>
        <axis xyz="1 0 0"/><limit lower="-1" upper="1" velocity="1"/>
      </joint>
      <joint name="t" type="fixed">
        <parent link="l2"/><child link="tip"/><origin xyz="0.1 0.05 0" rpy="0 0.2 0"/>
      </joint>
      <joint name="o" type="fixed">
        <parent link="base"/><child link="off"/><origin xyz="1 1 1"/>
      </joint>
    </robot>"#;

    fn iso(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
        Isometry3::from_parts(
            Vector3::from(xyz).into(),
            UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
        )
    }

    #[test]
    fn transforms_are_the_urdf_joints_with_their_motion() {
        let chain = Chain::from_urdf_str(XML, "base", "tip").expect("chain");
        let tree = FrameTree::from_urdf_str(XML, &chain).expect("tree");
        // `off` hangs off the base by a fixed joint: the chain knows it, so the tree has it.
        let names: Vec<_> = tree.edges().iter().map(|e| e.joint.as_str()).collect();
        assert_eq!(names, ["j1", "j2", "t", "o"]);
        let (a, d) = (0.7, 0.25);
        let q = chain.joint_vector(&[a, d]).expect("q");
        let frames = chain.forward(&q);
        let got: Vec<Isometry3<f64>> = tree.transforms(&frames).map(|(_, t)| t).collect();
        // The oracle: each URDF origin times its joint's own motion, written out by hand.
        let want = [
            iso([0.0, 0.0, 0.5], [0.0, 0.0, 0.3]) * iso([0.0, 0.0, 0.0], [0.0, 0.0, a]),
            iso([0.2, 0.0, 0.0], [0.1, 0.0, 0.0]) * iso([d, 0.0, 0.0], [0.0; 3]),
            iso([0.1, 0.05, 0.0], [0.0, 0.2, 0.0]),
            iso([1.0, 1.0, 1.0], [0.0; 3]),
        ];
        assert_eq!(got.len(), want.len());
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!(
                (g.translation.vector - w.translation.vector).norm() < 1e-12
                    && g.rotation.angle_to(&w.rotation) < 1e-12,
                "edge {i}: {g} != {w}"
            );
        }
        // Composed from the base they give the world pose forward kinematics gives.
        let composed = got[..3]
            .iter()
            .fold(Isometry3::identity(), |acc, t| acc * t);
        let tip = frames.isometry(&chain.tip());
        assert!((composed.translation.vector - tip.translation.vector).norm() < 1e-12);
        assert!(composed.rotation.angle_to(&tip.rotation) < 1e-12);
    }

    #[test]
    fn joint_vectors_from_outside_are_checked() {
        let chain = Chain::from_urdf_str(XML, "base", "tip").expect("chain");
        assert!(chain.joint_vector(&[0.1]).is_none(), "too few");
        assert!(chain.joint_vector(&[0.1, 0.2, 0.3]).is_none(), "too many");
        assert!(chain.joint_vector(&[0.1, f64::NAN]).is_none(), "NaN");
        let q = chain.joint_vector(&[0.1, 0.2]).expect("good");
        assert_eq!((q[0], q[1], q[2]), (0.1, 0.2, 0.0));
        let e = FrameTree::from_urdf_str("<robot", &chain).expect_err("broken");
        assert!(e.to_string().contains("<string>"), "{e}");
    }
}
