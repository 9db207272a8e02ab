//! Property tests (proptest) of URDF loading: random mutations of `config/robot/crops9.urdf`
//! (attributes deleted, numbers replaced by garbage, NaN, inf, wrong arity; joint types changed
//! to unknown or unsupported ones; cycles and second parents; lines deleted; text truncated).
//!
//! Properties: [`Chain::from_urdf_str`] never panics; every error names the source, and an
//! error about a joint names the joint that was mutated; a model that still loads is usable:
//! finite limits order, unit axes, positive velocity limits, and finite frames and Jacobians at
//! the middle of the joint ranges.
//!
//! Case count: proptest's default (256 per property) unless `PROPTEST_CASES` is set; the long
//! run is `PROPTEST_CASES=100000 cargo test --release -p touchplan-kinematics --test fuzz_urdf`
//! (docs/testing.md).

use nalgebra::Vector3;
use proptest::prelude::*;
use touchplan_kinematics::{Chain, ModelError};

const URDF: &str = include_str!("../../../config/robot/crops9.urdf");

/// One `name="value"` attribute in the text.
#[derive(Clone, Debug)]
struct Attr {
    /// Byte range of the value (between the quotes).
    start: usize,
    end: usize,
    /// Byte range of the whole `name="value"`.
    whole_start: usize,
    /// The attribute's name.
    name: String,
    /// The `<joint name=...>` element it is inside, if any.
    joint: Option<String>,
}

/// Every attribute of the text, with the joint element it belongs to.
fn attributes(text: &str) -> Vec<Attr> {
    let mut out = Vec::new();
    let mut joint: Option<String> = None;
    let bytes = text.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        if text[i..].starts_with("<!--") {
            i += text[i..].find("-->").map_or(text.len() - i, |e| e + 3);
            continue;
        }
        if text[i..].starts_with("</joint>") {
            joint = None;
        }
        if text[i..].starts_with("=\"") {
            let name_start = text[..i]
                .rfind(|c: char| c.is_whitespace())
                .map_or(0, |p| p + 1);
            let start = i + 2;
            let Some(len) = text[start..].find('"') else {
                break; // an unterminated value (truncated text)
            };
            let end = start + len;
            let name = text[name_start..i].to_string();
            let value = &text[start..end];
            // `<joint name="...">` opens a joint element.
            if name == "name" && text[..name_start].trim_end().ends_with("<joint") {
                joint = Some(value.to_string());
            }
            out.push(Attr {
                start,
                end,
                whole_start: name_start,
                name,
                joint: joint.clone(),
            });
            i = end + 1;
            continue;
        }
        i += 1;
    }
    out
}

/// Names of the joints in file order, with their `type` attribute and `<parent link>` attribute.
fn joints(attrs: &[Attr]) -> Vec<(String, usize, usize)> {
    let mut out = Vec::new();
    for (k, a) in attrs.iter().enumerate() {
        if a.name == "name" && a.joint.as_deref().is_some() {
            let j = a.joint.clone().expect("checked");
            if out.iter().any(|(n, _, _): &(String, usize, usize)| *n == j) {
                continue;
            }
            let ty = attrs[k..]
                .iter()
                .position(|b| b.name == "type" && b.joint.as_ref() == Some(&j))
                .map(|p| k + p);
            let parent = attrs[k..]
                .iter()
                .position(|b| b.name == "link" && b.joint.as_ref() == Some(&j))
                .map(|p| k + p);
            if let (Some(t), Some(p)) = (ty, parent) {
                out.push((j, t, p));
            }
        }
    }
    out
}

#[derive(Clone, Debug)]
enum Mutation {
    /// Replace the value of attribute n.
    Value(usize, String),
    /// Remove attribute n.
    Delete(usize),
    /// Set the type of joint n.
    JointType(usize, String),
    /// Make joint n's parent the child of joint m (m >= n: a cycle; m < n: a second child).
    Reparent(usize, usize),
    /// Delete line n.
    DeleteLine(usize),
    /// Duplicate line n.
    DuplicateLine(usize),
    /// Cut the text.
    Truncate(f64),
}

fn garbage() -> impl Strategy<Value = String> {
    prop_oneof![
        prop::sample::select(vec![
            "nan",
            "NaN",
            "inf",
            "-inf",
            "infinity",
            "1e309",
            "-1e309",
            "abc",
            "",
            " ",
            "1 2",
            "1 2 3 4",
            "0 0 0",
            "nan 0 0",
            "0 inf 0",
            "0 0 -inf",
            "1,2,3",
            "-1",
            "0",
            "1e-320",
            "0x10",
            "1e6",
            "-1e6 0 0",
            "revolute",
            "base_link",
            "link9",
            "tool0",
            "&amp;",
        ])
        .prop_map(str::to_string),
        any::<f64>().prop_map(|x| format!("{x}")),
        prop::array::uniform3(any::<f64>()).prop_map(|[a, b, c]| format!("{a} {b} {c}")),
        "[ -~&&[^\"<&]]{0,10}",
    ]
}

fn joint_type() -> impl Strategy<Value = String> {
    prop_oneof![
        prop::sample::select(vec![
            "floating",
            "planar",
            "spherical",
            "fixed",
            "continuous",
            "revolute",
            "prismatic",
            "Revolute",
            "",
            "screw",
            "ball",
        ])
        .prop_map(str::to_string),
        "[a-z]{1,8}",
    ]
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let idx = || any::<prop::sample::Index>().prop_map(|i| i.index(1 << 20));
    prop_oneof![
        5 => (idx(), garbage()).prop_map(|(i, v)| Mutation::Value(i, v)),
        2 => idx().prop_map(Mutation::Delete),
        2 => (idx(), joint_type()).prop_map(|(i, t)| Mutation::JointType(i, t)),
        2 => (idx(), idx()).prop_map(|(a, b)| Mutation::Reparent(a, b)),
        1 => idx().prop_map(Mutation::DeleteLine),
        1 => idx().prop_map(Mutation::DuplicateLine),
        1 => (0.0f64..1.0).prop_map(Mutation::Truncate),
    ]
}

/// Applies `m`; returns the new text and the joint the mutation was confined to (if any).
fn apply(text: &str, m: &Mutation) -> (String, Option<String>) {
    let attrs = attributes(text);
    let js = joints(&attrs);
    let replace = |start: usize, end: usize, with: &str| {
        let mut s = String::with_capacity(text.len());
        s.push_str(&text[..start]);
        s.push_str(with);
        s.push_str(&text[end..]);
        s
    };
    match m {
        Mutation::Value(n, v) if !attrs.is_empty() => {
            let a = &attrs[n % attrs.len()];
            (replace(a.start, a.end, v), a.joint.clone())
        }
        Mutation::Delete(n) if !attrs.is_empty() => {
            let a = &attrs[n % attrs.len()];
            (replace(a.whole_start, a.end + 1, ""), a.joint.clone())
        }
        Mutation::JointType(n, t) if !js.is_empty() => {
            let (name, ty, _) = &js[n % js.len()];
            let a = &attrs[*ty];
            (replace(a.start, a.end, t), Some(name.clone()))
        }
        Mutation::Reparent(n, k) if !js.is_empty() => {
            let (name, _, parent) = &js[n % js.len()];
            // The child link of joint k is the attribute after its parent link.
            let (_, _, other_parent) = &js[k % js.len()];
            let child = attrs
                .get(other_parent + 1)
                .map(|a| text[a.start..a.end].to_string())
                .unwrap_or_default();
            let a = &attrs[*parent];
            (replace(a.start, a.end, &child), Some(name.clone()))
        }
        Mutation::DeleteLine(n) | Mutation::DuplicateLine(n) => {
            let mut lines: Vec<&str> = text.lines().collect();
            let i = n % lines.len().max(1);
            if matches!(m, Mutation::DeleteLine(_)) {
                lines.remove(i);
            } else {
                let l = lines[i];
                lines.insert(i, l);
            }
            (lines.join("\n"), None)
        }
        Mutation::Truncate(f) => {
            let mut cut = (text.len() as f64 * f) as usize;
            while !text.is_char_boundary(cut) {
                cut -= 1;
            }
            (text[..cut].to_string(), None)
        }
        _ => (text.to_string(), None),
    }
}

fn check_usable(chain: &Chain) -> Result<(), TestCaseError> {
    prop_assert!(chain.dof() >= 1 && chain.dof() <= touchplan_kinematics::MAX_JOINTS);
    for j in chain.joints() {
        prop_assert!(j.lower <= j.upper, "{j:?}");
        prop_assert!(j.max_velocity > 0.0, "{j:?}");
        prop_assert!((j.axis.norm() - 1.0).abs() < 1e-9, "{j:?}");
        prop_assert!(
            j.origin.translation.vector.iter().all(|x| x.is_finite()),
            "{j:?}"
        );
    }
    let q = chain.mid_configuration();
    prop_assert!(q.iter().all(|x| x.is_finite()), "mid configuration {q:?}");
    let frames = chain.forward(&q);
    for name in chain.link_names() {
        let link = chain.link(name).expect("listed");
        let p = frames.point(&link, &Vector3::new(0.01, 0.02, 0.03));
        prop_assert!(p.iter().all(|x| x.is_finite()), "link {name} at {p:?}");
        let jac = frames.jacobian(&link, &Vector3::zeros());
        prop_assert!(jac.iter().all(|x| x.is_finite()), "Jacobian of {name}");
    }
    for c in chain.collisions() {
        let dbg = format!("{c:?}");
        prop_assert!(
            !dbg.contains("NaN") && !dbg.contains("inf"),
            "collision {dbg}"
        );
    }
    Ok(())
}

proptest! {
    /// One mutation at a time: the error (if any) names the source and, when the mutation was
    /// inside one joint element and the loader complains about a joint, that joint.
    #[test]
    fn one_mutation(m in mutation()) {
        let (text, joint) = apply(URDF, &m);
        match Chain::from_urdf_str(&text, "base_link", "tool0") {
            Ok(chain) => check_usable(&chain)?,
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(msg.starts_with("<string>: "), "no source in {msg:?}");
                prop_assert!(msg.len() > "<string>: ".len() + 5, "no reason in {msg:?}");
                if let (Some(j), ModelError::InvalidJoint { joint: named, .. }
                    | ModelError::UnsupportedJoint { joint: named, .. }) = (&joint, &e)
                {
                    prop_assert_eq!(named, j, "{}", msg);
                }
                if let ModelError::InvalidJoint { reason, .. } = &e {
                    prop_assert!(!reason.is_empty());
                }
            }
        }
    }

    /// Several mutations on top of each other: no panic, errors name the source, survivors
    /// are usable.
    #[test]
    fn stacked_mutations(ms in prop::collection::vec(mutation(), 2..6)) {
        let mut text = URDF.to_string();
        for m in &ms {
            text = apply(&text, m).0;
        }
        for (base, tip) in [("base_link", "tool0"), ("base_link", "tactile_link4"), ("link3", "link9")] {
            match Chain::from_urdf_str(&text, base, tip) {
                Ok(chain) => check_usable(&chain)?,
                Err(e) => {
                    let msg = e.to_string();
                    prop_assert!(msg.starts_with("<string>: "), "no source in {msg:?}");
                }
            }
        }
    }
}

/// The specific cases of the brief, each with the message it must carry.
#[test]
fn named_errors() {
    let attrs = attributes(URDF);
    let js = joints(&attrs);
    // The `nth` attribute `name` of joint `joint`.
    let nth = |joint: &str, name: &str, nth: usize| {
        attrs
            .iter()
            .enumerate()
            .filter(|(_, a)| a.joint.as_deref() == Some(joint) && a.name == name)
            .nth(nth)
            .map(|(i, _)| i)
            .unwrap_or_else(|| panic!("no {name} #{nth} in {joint}"))
    };
    let find = |joint: &str, name: &str| nth(joint, name, 0);
    let idx = |j: &str| js.iter().position(|(n, _, _)| n == j).expect("joint");
    let fails = std::cell::RefCell::new(Vec::new());
    let check = |m: Mutation, want: &[&str]| {
        let (text, _) = apply(URDF, &m);
        let Err(e) = Chain::from_urdf_str(&text, "base_link", "tool0") else {
            fails.borrow_mut().push(format!("{m:?} was accepted"));
            return;
        };
        let msg = e.to_string();
        eprintln!("{m:?}\n  -> {msg}");
        for w in want {
            if !msg.contains(w) {
                fails
                    .borrow_mut()
                    .push(format!("{m:?}: {msg:?} lacks {w:?}"));
            }
        }
    };
    // NaN / inf numbers in a joint.
    check(
        Mutation::Value(find("joint3", "velocity"), "nan".into()),
        &["joint3", "velocity"],
    );
    check(
        Mutation::Value(find("joint5", "lower"), "nan".into()),
        &["joint5", "limits"],
    );
    check(
        Mutation::Value(find("joint2", "xyz"), "0 inf 0".into()),
        &["joint2", "origin"],
    );
    check(
        Mutation::Value(nth("joint6", "xyz", 1), "0 0 0".into()),
        &["joint6", "axis"],
    );
    check(
        Mutation::Value(find("joint4", "upper"), "-5".into()),
        &["joint4", "lower"],
    );
    // Unsupported and unknown joint types.
    check(
        Mutation::JointType(idx("joint7"), "floating".into()),
        &["joint7", "floating"],
    );
    // A cycle: joint2's parent becomes link5 (a descendant of joint2).
    check(Mutation::Reparent(idx("joint2"), idx("joint5")), &["cycle"]);
    // link3 as the child of a second joint.
    check(
        Mutation::Value(nth("joint5", "link", 1), "link3".into()),
        &["link3", "not a tree"],
    );
    // Deleted velocity of a revolute joint: urdf-rs refuses it while parsing, and its serde
    // message names the attribute but not the element (`missing field `velocity``).
    check(Mutation::Delete(find("joint8", "velocity")), &["velocity"]);
    // A huge axis component: its norm overflows; it must not become a zero axis.
    check(
        Mutation::Value(nth("joint1", "xyz", 1), "0 0 -8e268".into()),
        &["joint1", "axis"],
    );
    // Garbage numbers and unknown types are urdf-rs parse errors: they say what is wrong but
    // not where (urdf-rs 0.10 reports `invalid float literal` without element or attribute).
    check(
        Mutation::Value(find("joint3", "velocity"), "abc".into()),
        &["cannot parse URDF", "float"],
    );
    check(
        Mutation::JointType(idx("joint7"), "screw".into()),
        &["screw"],
    );
    let fails = fails.into_inner();
    assert!(fails.is_empty(), "\n{}", fails.join("\n"));
}
