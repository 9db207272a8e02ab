//! World frames of one configuration and the position Jacobians derived from them.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::{JointVector, MAX_JOINTS, PositionJacobian};

/// A frame rigidly attached to a moving link of a [`Chain`](crate::Chain).
///
/// `index` is the number of actuated joints before the link: 0 is the base, `i` is the link
/// moved by joint `i` (1-based, so "link 4" of the 9-DOF arm is index 4). `offset` is the
/// frame relative to that moving frame (fixed URDF joints on the way are folded into it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkRef {
    /// Number of actuated joints between the base and this frame.
    pub index: usize,
    /// The frame relative to the moving frame `index`.
    pub offset: Isometry3<f64>,
}

impl LinkRef {
    /// A frame on the base (index 0) at `offset`.
    pub fn base(offset: Isometry3<f64>) -> Self {
        Self { index: 0, offset }
    }

    /// The same link, with `extra` appended to the offset (a sub-frame of this one).
    #[must_use]
    pub fn with_offset(&self, extra: &Isometry3<f64>) -> Self {
        Self {
            index: self.index,
            offset: self.offset * extra,
        }
    }
}

/// The world (= base link) frames of every moving link for one joint vector, produced by
/// [`Chain::forward`](crate::Chain::forward).
///
/// Fixed size and `Copy`: computing and querying it never allocates.
/// A NaN joint value yields NaN frames; validate inputs with
/// [`Chain::check`](crate::Chain::check) where they come from outside.
#[derive(Clone, Copy, Debug)]
pub struct LinkFrames {
    /// Rotation of moving frame `i` (0 = base = identity, `i` = the link moved by joint `i`).
    pub(crate) rotations: [Matrix3<f64>; MAX_JOINTS + 1],
    /// Origin of moving frame `i` (= the origin of joint `i`, 1-based).
    pub(crate) translations: [Vector3<f64>; MAX_JOINTS + 1],
    /// Joint `i`'s (0-based) unit axis in the world frame.
    pub(crate) axes: [Vector3<f64>; MAX_JOINTS],
    /// Bit `i` set: joint `i` (0-based) is prismatic.
    pub(crate) prismatic: u32,
    pub(crate) dof: usize,
}

impl Default for LinkFrames {
    /// Zero joints, every frame the identity: a buffer for [`Chain::forward_into`](crate::Chain::forward_into).
    #[inline]
    fn default() -> Self {
        Self {
            rotations: [Matrix3::identity(); MAX_JOINTS + 1],
            translations: [Vector3::zeros(); MAX_JOINTS + 1],
            axes: [Vector3::zeros(); MAX_JOINTS],
            prismatic: 0,
            dof: 0,
        }
    }
}

impl LinkFrames {
    /// Number of actuated joints of the chain that produced these frames.
    pub fn dof(&self) -> usize {
        self.dof
    }

    /// World pose of the moving frame `index` (0 = base; clamped to `dof`), i.e. the URDF frame
    /// of the link moved by joint `index`.
    #[inline]
    pub fn moving_frame(&self, index: usize) -> Isometry3<f64> {
        let i = index.min(self.dof);
        Isometry3::from_parts(
            Translation3::from(self.translations[i]),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                self.rotations[i],
            )),
        )
    }

    /// World unit axis of joint `i` (0-based), or zero beyond `dof`.
    #[inline]
    pub fn joint_axis(&self, i: usize) -> Vector3<f64> {
        if i < self.dof {
            self.axes[i]
        } else {
            Vector3::zeros()
        }
    }

    /// World position of joint `i`'s (0-based) origin, or zero beyond `dof`.
    #[inline]
    pub fn joint_origin(&self, i: usize) -> Vector3<f64> {
        if i < self.dof {
            self.translations[i + 1]
        } else {
            Vector3::zeros()
        }
    }

    /// World pose of the frame `link`.
    ///
    /// A `LinkRef` from another chain with an index beyond this chain's `dof` is clamped to the
    /// last moving frame (and asserts in debug builds).
    #[inline]
    pub fn isometry(&self, link: &LinkRef) -> Isometry3<f64> {
        debug_assert!(
            link.index <= self.dof,
            "LinkRef index {} > dof {}",
            link.index,
            self.dof
        );
        self.moving_frame(link.index) * link.offset
    }

    /// World orientation of the frame `link` (cheaper than [`isometry`](Self::isometry)).
    #[inline]
    pub fn rotation(&self, link: &LinkRef) -> Matrix3<f64> {
        let i = link.index.min(self.dof);
        self.rotations[i] * link.offset.rotation.to_rotation_matrix().matrix()
    }

    /// World position of the point `p_local`, given in the frame `link`.
    #[inline]
    pub fn point(&self, link: &LinkRef, p_local: &Vector3<f64>) -> Vector3<f64> {
        debug_assert!(
            link.index <= self.dof,
            "LinkRef index {} > dof {}",
            link.index,
            self.dof
        );
        let i = link.index.min(self.dof);
        let p_moving = link.offset.transform_point(&(*p_local).into()).coords;
        self.rotations[i] * p_moving + self.translations[i]
    }

    /// Position Jacobian `d p_world / d q` (3 x MAX_JOINTS) of the point `p_local` fixed in
    /// `link`; columns of joints after `link.index` and beyond `dof` are zero.
    ///
    /// Column `i`: `a_i` for a prismatic joint, `a_i x (p - o_i)` for a revolute one, with the
    /// joint's world axis `a_i` and origin `o_i` (this is `J_p` of eq. (13) and (17) when the
    /// point is the contact point r_p, and `J_w` of eq. (8) at the end effector).
    #[inline]
    pub fn jacobian(&self, link: &LinkRef, p_local: &Vector3<f64>) -> PositionJacobian {
        self.point_jacobian(link, p_local).1
    }

    /// [`point`](Self::point) and [`jacobian`](Self::jacobian) in one pass.
    #[inline]
    pub fn point_jacobian(
        &self,
        link: &LinkRef,
        p_local: &Vector3<f64>,
    ) -> (Vector3<f64>, PositionJacobian) {
        let p = self.point(link, p_local);
        let mut jac = PositionJacobian::zeros();
        let n = link.index.min(self.dof);
        for i in 0..n {
            let col = if self.prismatic & (1 << i) != 0 {
                self.axes[i]
            } else {
                self.axes[i].cross(&(p - self.translations[i + 1]))
            };
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&col);
        }
        (p, jac)
    }

    /// [`point`](Self::point) and `J^T v` for the [`jacobian`](Self::jacobian) `J` of that
    /// point and a 3-D vector `v` (e.g. a force or a direction), without forming `J`: one
    /// entry per joint before `link.index`, zero beyond (the chain's own dof, not
    /// [`MAX_JOINTS`]).
    #[inline]
    pub fn point_jacobian_transpose_mul(
        &self,
        link: &LinkRef,
        p_local: &Vector3<f64>,
        v: &Vector3<f64>,
    ) -> (Vector3<f64>, JointVector) {
        let p = self.point(link, p_local);
        let mut out = JointVector::zeros();
        let n = link.index.min(self.dof);
        for i in 0..n {
            let col = if self.prismatic & (1 << i) != 0 {
                self.axes[i]
            } else {
                self.axes[i].cross(&(p - self.translations[i + 1]))
            };
            out[i] = col.dot(v);
        }
        (p, out)
    }
}
