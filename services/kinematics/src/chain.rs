//! The serial chain: joint data in fixed-size arrays, forward kinematics.

use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Vector3};

use crate::geometry::Collision;
use crate::{Joint, JointKind, JointVector, LinkFrames, LinkRef, MAX_JOINTS, ModelError};

/// A serial kinematic chain from a base link to a tip link, loaded from URDF.
///
/// Loading allocates (names, joint list); [`forward`](Self::forward) and everything on
/// [`LinkFrames`] do not.
///
/// ```
/// use touchplan_kinematics::{Chain, JointVector};
/// let xml = r#"<robot name="r">
///   <link name="base"/><link name="l1"/><link name="tip"/>
///   <joint name="j1" type="revolute">
///     <parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
///     <limit lower="-3" upper="3" velocity="2"/>
///   </joint>
///   <joint name="t" type="fixed">
///     <parent link="l1"/><child link="tip"/><origin xyz="1 0 0"/>
///   </joint>
/// </robot>"#;
/// let chain = Chain::from_urdf_str(xml, "base", "tip").unwrap();
/// let mut q = JointVector::zeros();
/// q[0] = std::f64::consts::FRAC_PI_2;
/// let frames = chain.forward(&q);
/// let p = frames.point(&chain.tip(), &nalgebra::Vector3::zeros());
/// assert!((p - nalgebra::Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
/// ```
#[derive(Clone, Debug)]
pub struct Chain {
    pub(crate) source: String,
    pub(crate) base: String,
    pub(crate) tip_name: String,
    pub(crate) joints: Vec<Joint>,
    /// Every named frame reachable: path links and their fixed children.
    pub(crate) links: Vec<(String, LinkRef)>,
    pub(crate) collisions: Vec<Collision>,
    pub(crate) tip: LinkRef,
    pub(crate) dof: usize,
    /// Per-joint constants of the forward recursion, specialized at load time.
    pub(crate) steps: [Step; MAX_JOINTS],
    /// Bit `i`: joint `i` is prismatic.
    pub(crate) prismatic: u32,
    pub(crate) lower: JointVector,
    pub(crate) upper: JointVector,
    pub(crate) max_velocity: JointVector,
}

impl Chain {
    /// Load the chain `base` -> `tip` from a URDF file.
    ///
    /// # Errors
    /// [`ModelError`] naming the file and the offending element: unreadable or malformed XML,
    /// unknown links, no path from `base` to `tip`, more than [`MAX_JOINTS`] actuated joints,
    /// floating/planar/spherical joints, zero axes, bad limits.
    pub fn from_urdf_file(path: &Path, base: &str, tip: &str) -> Result<Chain, ModelError> {
        let file = path.display().to_string();
        let robot = urdf_rs::read_file(path).map_err(|source| ModelError::Parse {
            file: file.clone(),
            source,
        })?;
        crate::load::build(&robot, file, base, tip)
    }

    /// Load the chain `base` -> `tip` from URDF text (errors name the source `<string>`).
    ///
    /// # Errors
    /// As [`from_urdf_file`](Self::from_urdf_file).
    pub fn from_urdf_str(xml: &str, base: &str, tip: &str) -> Result<Chain, ModelError> {
        let file = "<string>".to_owned();
        let robot = urdf_rs::read_from_string(xml).map_err(|source| ModelError::Parse {
            file: file.clone(),
            source,
        })?;
        crate::load::build(&robot, file, base, tip)
    }

    /// Number of actuated joints.
    pub fn dof(&self) -> usize {
        self.dof
    }

    /// The actuated joints, base first.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Index (0-based, into [`joints`](Self::joints) and joint vectors) of the named joint.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Where the model came from (file path or `<string>`).
    pub fn source(&self) -> &str {
        &self.source
    }

    /// Name of the base link (the world frame of [`LinkFrames`]).
    pub fn base_name(&self) -> &str {
        &self.base
    }

    /// Name of the tip link.
    pub fn tip_name(&self) -> &str {
        &self.tip_name
    }

    /// The frame of any URDF link on the base..tip path, or attached to one of them by fixed
    /// joints (e.g. a sensor frame like `tactile_link4`).
    pub fn link(&self, name: &str) -> Option<LinkRef> {
        self.links.iter().find(|(n, _)| n == name).map(|(_, l)| *l)
    }

    /// Names of all frames [`link`](Self::link) knows, in walk order.
    pub fn link_names(&self) -> impl Iterator<Item = &str> {
        self.links.iter().map(|(n, _)| n.as_str())
    }

    /// The tip frame.
    pub fn tip(&self) -> LinkRef {
        self.tip
    }

    /// Collision shapes of the known links (URDF `<collision>`; meshes are skipped).
    pub fn collisions(&self) -> &[Collision] {
        &self.collisions
    }

    /// Lower position limits (`-inf` for continuous joints; 0 beyond `dof`).
    pub fn lower_limits(&self) -> &JointVector {
        &self.lower
    }

    /// Upper position limits (`+inf` for continuous joints; 0 beyond `dof`).
    pub fn upper_limits(&self) -> &JointVector {
        &self.upper
    }

    /// Velocity limits (m/s or rad/s; 0 beyond `dof`).
    pub fn velocity_limits(&self) -> &JointVector {
        &self.max_velocity
    }

    /// The middle of each joint's range (0 for unbounded joints and beyond `dof`).
    pub fn mid_configuration(&self) -> JointVector {
        let mut q = JointVector::zeros();
        for i in 0..self.dof {
            let (lo, hi) = (self.lower[i], self.upper[i]);
            q[i] = if lo.is_finite() && hi.is_finite() {
                0.5 * (lo + hi)
            } else {
                0.0
            };
        }
        q
    }

    /// World frames of all moving links at `q` (entries beyond `dof` are ignored).
    ///
    /// Frame `i + 1` = frame `i` * `pre_i` * motion of joint `i` (rotation about / translation
    /// along its axis), on rotation matrices; joints whose axis is a coordinate axis and fixed
    /// transforms without rotation take cheaper specialized paths. No allocation.
    #[inline]
    pub fn forward(&self, q: &JointVector) -> LinkFrames {
        let mut out = LinkFrames::default();
        self.forward_into(q, &mut out);
        out
    }

    /// [`forward`](Self::forward) into an existing buffer (no initialization, no copy of the
    /// 2 KiB result: the cheapest form for a control loop that keeps one `LinkFrames`).
    /// Entries of `out` beyond this chain's `dof` are left as they were; every accessor of
    /// [`LinkFrames`] clamps to `dof`, so they are never read.
    #[inline]
    pub fn forward_into(&self, q: &JointVector, out: &mut LinkFrames) {
        out.dof = self.dof;
        out.prismatic = self.prismatic;
        out.rotations[0] = Matrix3::identity();
        out.translations[0] = Vector3::zeros();
        // All sines and cosines first: independent of the frame recursion, so the libm calls
        // do not sit on its dependency chain.
        let mut sc = [(0.0, 1.0); MAX_JOINTS];
        for (i, (step, sc)) in self
            .steps
            .iter()
            .zip(sc.iter_mut())
            .enumerate()
            .take(self.dof)
        {
            if self.prismatic & (1 << i) == 0 {
                *sc = (step.sign * q[i]).sin_cos();
            }
        }
        let mut rot = Matrix3::identity();
        let mut pos = Vector3::zeros();
        for (i, step) in self.steps.iter().enumerate().take(self.dof) {
            // joint frame = current moving frame * pre
            pos += rot * step.pre_translation;
            if let Some(r) = &step.pre_rotation {
                rot *= r;
            }
            let qi = step.sign * q[i];
            let axis_world = match step.axis {
                AxisKind::X => rot.column(0).into_owned(),
                AxisKind::Y => rot.column(1).into_owned(),
                AxisKind::Z => rot.column(2).into_owned(),
                AxisKind::General(a) => rot * a,
            };
            if self.prismatic & (1 << i) != 0 {
                pos += axis_world * qi;
            } else {
                let (s, c) = sc[i];
                match step.axis {
                    AxisKind::X => rotate_columns(&mut rot, 1, 2, c, s),
                    AxisKind::Y => rotate_columns(&mut rot, 2, 0, c, s),
                    AxisKind::Z => rotate_columns(&mut rot, 0, 1, c, s),
                    AxisKind::General(a) => rot *= rodrigues(&a, c, s),
                }
            }
            out.axes[i] = axis_world * step.sign;
            out.rotations[i + 1] = rot;
            out.translations[i + 1] = pos;
        }
    }

    /// An upper bound of the distance from the base origin to the tip over every configuration
    /// within the limits: the lengths between consecutive joint origins, plus every prismatic
    /// joint's largest travel, plus the tip's offset from the last moving frame. A task-space
    /// goal farther than this cannot be reached (the planner refuses it). Infinite if a
    /// prismatic joint is unbounded.
    pub fn reach(&self) -> f64 {
        let mut r = self.tip.offset.translation.vector.norm();
        for (i, step) in self.steps.iter().enumerate().take(self.dof) {
            r += step.pre_translation.norm();
            if self.prismatic & (1 << i) != 0 {
                r += self.lower[i].abs().max(self.upper[i].abs());
            }
        }
        r
    }

    /// An upper bound of the tip's speed with every joint at its velocity limit: each revolute
    /// joint contributes its limit times [`reach`](Self::reach), each prismatic joint its limit
    /// (m/s). A task-space motion faster than this cannot be followed.
    pub fn max_tip_speed(&self) -> f64 {
        let reach = self.reach();
        (0..self.dof)
            .map(|i| {
                if self.prismatic & (1 << i) != 0 {
                    self.max_velocity[i]
                } else {
                    self.max_velocity[i] * reach
                }
            })
            .sum()
    }

    /// `q` with every joint clamped into its position limits (entries beyond `dof` set to 0).
    /// NaN entries stay NaN: check with [`check`](Self::check).
    pub fn clamp_to_limits(&self, q: &JointVector) -> JointVector {
        let mut out = JointVector::zeros();
        for i in 0..self.dof {
            out[i] = q[i].max(self.lower[i]).min(self.upper[i]);
            if q[i].is_nan() {
                out[i] = f64::NAN;
            }
        }
        out
    }

    /// True if every joint is within its position limits (with tolerance `tol`).
    pub fn within_limits(&self, q: &JointVector, tol: f64) -> bool {
        (0..self.dof).all(|i| q[i] >= self.lower[i] - tol && q[i] <= self.upper[i] + tol)
    }

    /// Largest factor `s` in `(0, 1]` such that `s * qd` respects every joint's velocity limit
    /// (eq. (8)'s output scaled uniformly, keeping its direction). 1 if already within.
    pub fn velocity_scale(&self, qd: &JointVector) -> f64 {
        let mut s: f64 = 1.0;
        for i in 0..self.dof {
            let v = qd[i].abs();
            if v > self.max_velocity[i] {
                s = s.min(self.max_velocity[i] / v);
            }
        }
        s
    }

    /// Check that `q` is usable: finite in the first `dof` entries.
    ///
    /// # Errors
    /// The 0-based index of the first non-finite entry.
    pub fn check(&self, q: &JointVector) -> Result<(), usize> {
        match (0..self.dof).find(|&i| !q[i].is_finite()) {
            Some(i) => Err(i),
            None => Ok(()),
        }
    }

    /// Kind of joint `i` (0-based).
    pub fn kind(&self, i: usize) -> Option<JointKind> {
        self.joints.get(i).map(|j| j.kind)
    }
}

/// How a joint's axis sits in its joint frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum AxisKind {
    /// Along +x (times `Step::sign`).
    X,
    /// Along +y (times `Step::sign`).
    Y,
    /// Along +z (times `Step::sign`).
    Z,
    /// Any other unit axis.
    General(Vector3<f64>),
}

/// Constants of one joint's forward step: the fixed transform from the previous moving frame to
/// the joint frame, and the axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Step {
    pub(crate) pre_translation: Vector3<f64>,
    /// `None` when the fixed transform has no rotation (the common `rpy="0 0 0"`).
    pub(crate) pre_rotation: Option<Matrix3<f64>>,
    pub(crate) axis: AxisKind,
    /// +1, or -1 for an axis along a negative coordinate axis.
    pub(crate) sign: f64,
}

impl Step {
    pub(crate) const IDENTITY: Step = Step {
        pre_translation: Vector3::new(0.0, 0.0, 0.0),
        pre_rotation: None,
        axis: AxisKind::Z,
        sign: 1.0,
    };

    /// Specialize a joint frame `pre` and unit `axis`.
    pub(crate) fn new(pre: &Isometry3<f64>, axis: &Vector3<f64>) -> Step {
        let rot = pre.rotation.to_rotation_matrix().into_inner();
        let pre_rotation = if (rot - Matrix3::identity()).amax() == 0.0 {
            None
        } else {
            Some(rot)
        };
        let mut sign = 1.0;
        let mut kind = AxisKind::General(*axis);
        for (k, which) in [AxisKind::X, AxisKind::Y, AxisKind::Z]
            .into_iter()
            .enumerate()
        {
            let others_zero = (0..3).all(|m| m == k || axis[m] == 0.0);
            if others_zero && axis[k].abs() == 1.0 {
                kind = which;
                sign = axis[k];
            }
        }
        Step {
            pre_translation: pre.translation.vector,
            pre_rotation,
            axis: kind,
            sign,
        }
    }
}

/// `rot * R_axis(angle)` for a coordinate axis: mixes columns `a` and `b` in place
/// (`(a, b)` = (y, z) for x, (z, x) for y, (x, y) for z).
#[inline(always)]
fn rotate_columns(rot: &mut Matrix3<f64>, a: usize, b: usize, c: f64, s: f64) {
    let ca = rot.column(a).into_owned();
    let cb = rot.column(b).into_owned();
    rot.set_column(a, &(ca * c + cb * s));
    rot.set_column(b, &(cb * c - ca * s));
}

/// Rotation matrix about the unit axis `a` by the angle with cosine `c` and sine `s`.
#[inline(always)]
fn rodrigues(a: &Vector3<f64>, c: f64, s: f64) -> Matrix3<f64> {
    let t = 1.0 - c;
    let (x, y, z) = (a.x, a.y, a.z);
    Matrix3::new(
        t * x * x + c,
        t * x * y - s * z,
        t * x * z + s * y,
        t * x * y + s * z,
        t * y * y + c,
        t * y * z - s * x,
        t * x * z - s * y,
        t * y * z + s * x,
        t * z * z + c,
    )
}
