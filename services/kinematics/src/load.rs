//! URDF -> [`Chain`]: walk the tree from base to tip, fold fixed joints, validate.
//! Runs at start-up only; allocates freely.

use std::collections::HashMap;

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use urdf_rs::{Geometry, JointType, Pose, Robot};

use crate::chain::Step;
use crate::geometry::{Collision, Shape};
use crate::{Chain, Joint, JointKind, JointVector, LinkRef, MAX_JOINTS, ModelError};

/// URDF `<origin xyz rpy>` as an isometry: `R = Rz(yaw) Ry(pitch) Rx(roll)`.
pub(crate) fn pose_to_isometry(pose: &Pose) -> Isometry3<f64> {
    let [x, y, z] = pose.xyz.0;
    let [roll, pitch, yaw] = pose.rpy.0;
    // nalgebra applies roll first, then pitch, then yaw: Rz * Ry * Rx, the URDF convention.
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

fn finite_pose(pose: &Pose) -> bool {
    pose.xyz
        .0
        .iter()
        .chain(pose.rpy.0.iter())
        .all(|v| v.is_finite())
}

fn joint_type_name(t: &JointType) -> &'static str {
    match t {
        JointType::Revolute => "revolute",
        JointType::Continuous => "continuous",
        JointType::Prismatic => "prismatic",
        JointType::Fixed => "fixed",
        JointType::Floating => "floating",
        JointType::Planar => "planar",
        JointType::Spherical => "spherical",
    }
}

pub(crate) fn build(
    robot: &Robot,
    file: String,
    base: &str,
    tip: &str,
) -> Result<Chain, ModelError> {
    for (link, role) in [(base, "base"), (tip, "tip")] {
        if !robot.links.iter().any(|l| l.name == link) {
            return Err(ModelError::UnknownLink {
                file,
                link: link.to_owned(),
                role,
            });
        }
    }
    if base == tip {
        return Err(ModelError::NoJoints {
            file,
            base: base.to_owned(),
            tip: tip.to_owned(),
        });
    }
    // child link -> index of the joint that has it as child
    let mut parent_joint: HashMap<&str, usize> = HashMap::new();
    for (i, j) in robot.joints.iter().enumerate() {
        if let Some(prev) = parent_joint.insert(j.child.link.as_str(), i) {
            return Err(ModelError::NoPath {
                file,
                base: base.to_owned(),
                tip: tip.to_owned(),
                reason: format!(
                    "link `{}` is the child of two joints, `{}` and `{}` (not a tree)",
                    j.child.link, robot.joints[prev].name, j.name
                ),
            });
        }
    }

    // Walk up from the tip to the base.
    let mut path: Vec<usize> = Vec::new();
    let mut cur = tip;
    while cur != base {
        let Some(&ji) = parent_joint.get(cur) else {
            return Err(ModelError::NoPath {
                file,
                base: base.to_owned(),
                tip: tip.to_owned(),
                reason: format!("reached the root link `{cur}` without meeting the base"),
            });
        };
        if path.len() > robot.joints.len() {
            return Err(ModelError::NoPath {
                file,
                base: base.to_owned(),
                tip: tip.to_owned(),
                reason: "the joint graph has a cycle".to_owned(),
            });
        }
        path.push(ji);
        cur = robot.joints[ji].parent.link.as_str();
    }
    path.reverse();

    let mut joints: Vec<Joint> = Vec::new();
    let mut steps = [Step::IDENTITY; MAX_JOINTS];
    let mut prismatic = 0_u32;
    let mut lower = JointVector::zeros();
    let mut upper = JointVector::zeros();
    let mut max_velocity = JointVector::zeros();
    let mut links: Vec<(String, LinkRef)> =
        vec![(base.to_owned(), LinkRef::base(Isometry3::identity()))];

    let count = path
        .iter()
        .filter(|&&ji| !matches!(robot.joints[ji].joint_type, JointType::Fixed))
        .count();
    if count > MAX_JOINTS {
        return Err(ModelError::TooManyJoints {
            file,
            base: base.to_owned(),
            tip: tip.to_owned(),
            count,
            max: MAX_JOINTS,
        });
    }
    if count == 0 {
        return Err(ModelError::NoJoints {
            file,
            base: base.to_owned(),
            tip: tip.to_owned(),
        });
    }

    // Transform from the current moving frame to the current link frame.
    let mut acc = Isometry3::identity();
    for &ji in &path {
        let uj = &robot.joints[ji];
        let invalid = |reason: String| ModelError::InvalidJoint {
            file: file.clone(),
            joint: uj.name.clone(),
            reason,
        };
        if !finite_pose(&uj.origin) {
            return Err(invalid("origin has a non-finite xyz or rpy".to_owned()));
        }
        let origin = pose_to_isometry(&uj.origin);
        let kind = match uj.joint_type {
            JointType::Fixed => {
                acc *= origin;
                links.push((
                    uj.child.link.clone(),
                    LinkRef {
                        index: joints.len(),
                        offset: acc,
                    },
                ));
                continue;
            }
            JointType::Revolute | JointType::Continuous => JointKind::Revolute,
            JointType::Prismatic => JointKind::Prismatic,
            ref other => {
                return Err(ModelError::UnsupportedJoint {
                    file,
                    joint: uj.name.clone(),
                    kind: format!("type `{}`", joint_type_name(other)),
                });
            }
        };
        if let Some(mimic) = &uj.mimic {
            return Err(ModelError::UnsupportedJoint {
                file,
                joint: uj.name.clone(),
                kind: format!(
                    "<mimic joint=\"{}\"> (a coupled joint is not an independent DOF)",
                    mimic.joint
                ),
            });
        }
        let raw_axis = Vector3::from(uj.axis.xyz.0);
        // The norm, not the components: a huge finite component overflows it to inf, and
        // normalizing by inf would give a zero axis.
        let norm = raw_axis.norm();
        if !norm.is_finite() || norm < 1e-9 {
            return Err(invalid(format!(
                "axis {:?} is zero, not finite or too large",
                uj.axis.xyz.0
            )));
        }
        let axis = Unit::new_normalize(raw_axis);
        let lim = &uj.limit;
        let (lo, hi, vel) = if uj.joint_type == JointType::Continuous {
            let vel = if lim.velocity > 0.0 {
                lim.velocity
            } else {
                f64::INFINITY
            };
            (f64::NEG_INFINITY, f64::INFINITY, vel)
        } else {
            (lim.lower, lim.upper, lim.velocity)
        };
        if lo.is_nan() || hi.is_nan() || lo > hi {
            return Err(invalid(format!("limits lower {lo} > upper {hi} (or NaN)")));
        }
        if vel.is_nan() || vel <= 0.0 {
            return Err(invalid(format!(
                "velocity limit {vel} must be > 0 (a {} joint needs <limit ... velocity=\"...\"/>)",
                joint_type_name(&uj.joint_type)
            )));
        }
        let i = joints.len();
        steps[i] = Step::new(&(acc * origin), &axis);
        if kind == JointKind::Prismatic {
            prismatic |= 1 << i;
        }
        lower[i] = lo;
        upper[i] = hi;
        max_velocity[i] = vel;
        joints.push(Joint {
            name: uj.name.clone(),
            kind,
            lower: lo,
            upper: hi,
            max_velocity: vel,
            axis: axis.into_inner(),
            origin,
            parent: uj.parent.link.clone(),
            child: uj.child.link.clone(),
        });
        acc = Isometry3::identity();
        links.push((
            uj.child.link.clone(),
            LinkRef {
                index: joints.len(),
                offset: acc,
            },
        ));
    }
    let tip_ref = links
        .last()
        .map(|(_, l)| *l)
        .unwrap_or(LinkRef::base(Isometry3::identity()));

    // Fixed children of path links (sensor frames, tool frames off the path), recursively.
    let mut k = 0;
    while k < links.len() {
        let (parent_name, parent_ref) = (links[k].0.clone(), links[k].1);
        for uj in robot.joints.iter() {
            if uj.joint_type != JointType::Fixed || uj.parent.link != parent_name {
                continue;
            }
            if links.iter().any(|(n, _)| *n == uj.child.link) {
                continue;
            }
            if !finite_pose(&uj.origin) {
                return Err(ModelError::InvalidJoint {
                    file,
                    joint: uj.name.clone(),
                    reason: "origin has a non-finite xyz or rpy".to_owned(),
                });
            }
            links.push((
                uj.child.link.clone(),
                parent_ref.with_offset(&pose_to_isometry(&uj.origin)),
            ));
        }
        k += 1;
    }

    let collisions = collect_collisions(robot, &file, &links)?;

    Ok(Chain {
        source: file,
        base: base.to_owned(),
        tip_name: tip.to_owned(),
        dof: joints.len(),
        joints,
        links,
        collisions,
        tip: tip_ref,
        steps,
        prismatic,
        lower,
        upper,
        max_velocity,
    })
}

fn collect_collisions(
    robot: &Robot,
    file: &str,
    links: &[(String, LinkRef)],
) -> Result<Vec<Collision>, ModelError> {
    let mut out = Vec::new();
    for (name, frame) in links {
        let Some(link) = robot.links.iter().find(|l| &l.name == name) else {
            continue;
        };
        for c in &link.collision {
            let bad = |reason: String| ModelError::InvalidGeometry {
                file: file.to_owned(),
                link: name.clone(),
                reason,
            };
            let positive = |v: f64| v.is_finite() && v > 0.0;
            let shape = match &c.geometry {
                Geometry::Box { size } => {
                    if !size.0.iter().all(|&v| positive(v)) {
                        return Err(bad(format!("box size {:?} must be positive", size.0)));
                    }
                    Shape::Box {
                        size: Vector3::from(size.0),
                    }
                }
                Geometry::Cylinder { radius, length } => {
                    if !positive(*radius) || !positive(*length) {
                        return Err(bad(format!(
                            "cylinder radius {radius} length {length} must be positive"
                        )));
                    }
                    Shape::Cylinder {
                        radius: *radius,
                        length: *length,
                    }
                }
                Geometry::Capsule { radius, length } => {
                    if !positive(*radius) || !positive(*length) {
                        return Err(bad(format!(
                            "capsule radius {radius} length {length} must be positive"
                        )));
                    }
                    Shape::Capsule {
                        radius: *radius,
                        length: *length,
                    }
                }
                Geometry::Sphere { radius } => {
                    if !positive(*radius) {
                        return Err(bad(format!("sphere radius {radius} must be positive")));
                    }
                    Shape::Sphere { radius: *radius }
                }
                Geometry::Mesh { .. } => continue,
            };
            if !finite_pose(&c.origin) {
                return Err(bad(
                    "collision origin has a non-finite xyz or rpy".to_owned()
                ));
            }
            out.push(Collision {
                link: name.clone(),
                frame: frame.with_offset(&pose_to_isometry(&c.origin)),
                shape,
            });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix3, Rotation3};
    use urdf_rs::Vec3;

    use super::*;
    use crate::Chain;

    #[test]
    fn rpy_is_rz_ry_rx() {
        let (r, p, y) = (0.3_f64, -0.7_f64, 1.1_f64);
        let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, r.cos(), -r.sin(), 0.0, r.sin(), r.cos());
        let ry = Matrix3::new(p.cos(), 0.0, p.sin(), 0.0, 1.0, 0.0, -p.sin(), 0.0, p.cos());
        let rz = Matrix3::new(y.cos(), -y.sin(), 0.0, y.sin(), y.cos(), 0.0, 0.0, 0.0, 1.0);
        let pose = Pose {
            xyz: Vec3([1.0, 2.0, 3.0]),
            rpy: Vec3([r, p, y]),
        };
        let iso = pose_to_isometry(&pose);
        let got: Rotation3<f64> = iso.rotation.to_rotation_matrix();
        assert!((got.matrix() - rz * ry * rx).norm() < 1e-14);
        assert_eq!(iso.translation.vector, Vector3::new(1.0, 2.0, 3.0));
    }

    fn robot(joints: &str) -> String {
        format!(
            r#"<robot name="t"><link name="a"/><link name="b"/><link name="c"/><link name="d"/>{joints}</robot>"#
        )
    }

    const J_AB: &str = r#"<joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1"/></joint>"#;

    fn err(xml: &str, base: &str, tip: &str) -> String {
        match Chain::from_urdf_str(xml, base, tip) {
            Ok(_) => panic!("expected an error"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn unknown_links_are_named() {
        let xml = robot(J_AB);
        let e = err(&xml, "a", "zz");
        assert!(
            e.contains("<string>") && e.contains("`zz`") && e.contains("tip"),
            "{e}"
        );
        let e = err(&xml, "zz", "b");
        assert!(e.contains("`zz`") && e.contains("base"), "{e}");
    }

    #[test]
    fn no_path_is_an_error() {
        // c is not below a; b is not above c
        let e = err(&robot(J_AB), "a", "c");
        assert!(e.contains("no kinematic path") && e.contains("`c`"), "{e}");
        // reversed direction: the tip above the base
        let e = err(&robot(J_AB), "b", "a");
        assert!(e.contains("no kinematic path"), "{e}");
    }

    #[test]
    fn floating_and_planar_are_rejected() {
        for kind in ["floating", "planar"] {
            let xml = robot(&format!(
                r#"{J_AB}<joint name="bad" type="{kind}"><parent link="b"/><child link="c"/></joint>"#
            ));
            let e = err(&xml, "a", "c");
            assert!(e.contains("`bad`") && e.contains(kind), "{e}");
        }
    }

    #[test]
    fn mimic_joints_are_rejected() {
        let xml = robot(&format!(
            r#"{J_AB}<joint name="m" type="revolute"><parent link="b"/><child link="c"/>
               <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1"/>
               <mimic joint="j1" multiplier="2"/></joint>"#
        ));
        let e = err(&xml, "a", "c");
        assert!(e.contains("`m`") && e.contains("mimic"), "{e}");
    }

    #[test]
    fn zero_axis_and_bad_limits_are_rejected() {
        let xml = robot(
            r#"<joint name="z" type="revolute"><parent link="a"/><child link="b"/>
            <axis xyz="0 0 0"/><limit lower="-1" upper="1" velocity="1"/></joint>"#,
        );
        let e = err(&xml, "a", "b");
        assert!(e.contains("`z`") && e.contains("axis"), "{e}");
        let xml = robot(
            r#"<joint name="l" type="prismatic"><parent link="a"/><child link="b"/>
            <axis xyz="0 0 1"/><limit lower="1" upper="-1" velocity="1"/></joint>"#,
        );
        let e = err(&xml, "a", "b");
        assert!(e.contains("`l`") && e.contains("limits"), "{e}");
        let xml = robot(
            r#"<joint name="v" type="revolute"><parent link="a"/><child link="b"/>
            <axis xyz="0 0 1"/></joint>"#,
        );
        let e = err(&xml, "a", "b");
        assert!(e.contains("`v`") && e.contains("velocity"), "{e}");
    }

    #[test]
    fn too_many_joints_is_an_error() {
        let mut links = String::new();
        let mut joints = String::new();
        for i in 0..=MAX_JOINTS + 1 {
            links.push_str(&format!(r#"<link name="l{i}"/>"#));
            if i > 0 {
                joints.push_str(&format!(
                    r#"<joint name="j{i}" type="continuous"><parent link="l{}"/><child link="l{i}"/></joint>"#,
                    i - 1
                ));
            }
        }
        let xml = format!(r#"<robot name="t">{links}{joints}</robot>"#);
        let n = MAX_JOINTS + 1;
        let e = err(&xml, "l0", &format!("l{n}"));
        assert!(
            e.contains("17 actuated joints") && e.contains("at most 16"),
            "{e}"
        );
        // exactly MAX_JOINTS is fine
        let chain =
            Chain::from_urdf_str(&xml, "l0", &format!("l{MAX_JOINTS}")).expect("16 joints load");
        assert_eq!(chain.dof(), MAX_JOINTS);
    }

    #[test]
    fn parse_errors_name_the_file() {
        let e = Chain::from_urdf_file(std::path::Path::new("/nonexistent/x.urdf"), "a", "b")
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("/nonexistent/x.urdf"), "{e}");
        let e = err("<robot name='t'><link name='a'>", "a", "b");
        assert!(e.contains("<string>") && e.contains("parse"), "{e}");
    }

    #[test]
    fn continuous_joint_is_unbounded_and_fixed_children_are_merged() {
        let xml = robot(
            r#"<joint name="c1" type="continuous"><parent link="a"/><child link="b"/>
               <origin xyz="0 0 1"/><axis xyz="0 0 2"/></joint>
               <joint name="f" type="fixed"><parent link="b"/><child link="c"/>
               <origin xyz="1 0 0"/></joint>
               <joint name="s" type="fixed"><parent link="b"/><child link="d"/>
               <origin xyz="0 1 0"/></joint>"#,
        );
        let chain = Chain::from_urdf_str(&xml, "a", "c").expect("loads");
        assert_eq!(chain.dof(), 1);
        let j = &chain.joints()[0];
        assert!(!j.is_bounded() && j.max_velocity.is_infinite());
        assert_eq!(j.axis, Vector3::new(0.0, 0.0, 1.0));
        let d = chain.link("d").expect("fixed child off the path is known");
        assert_eq!(d.index, 1);
        assert_eq!(chain.tip().index, 1);
        assert_eq!(
            chain.tip().offset.translation.vector,
            Vector3::new(1.0, 0.0, 0.0)
        );
    }
}
