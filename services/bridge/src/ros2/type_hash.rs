//! ROS 2 type hashes (REP 2011, "RIHS01"): the SHA-256 of a message type's description as
//! JSON, the type and every type it refers to, in the exact text form of
//! `rosidl_generator_type_description` (fields `name` and `type` {`type_id`, `capacity`,
//! `string_capacity`, `nested_type_name`}, the default values left out, the referenced types
//! sorted by name, separators `", "` and `": "`). rmw_zenoh puts the hash into every key
//! expression and liveliness token: a ROS 2 node only matches a publisher whose type hash is
//! its own.
//!
//! The descriptions below are those of the ROS 2 interfaces (`sensor_msgs/msg/JointState`,
//! `geometry_msgs/msg/WrenchStamped`, `geometry_msgs/msg/PointStamped` and what they hold);
//! the tests check the hashes against the values ROS 2 generates.

/// `type_description_interfaces/msg/FieldType` ids used here.
mod field {
    pub const NESTED: u8 = 1;
    pub const INT32: u8 = 6;
    pub const UINT32: u8 = 7;
    pub const DOUBLE: u8 = 11;
    pub const STRING: u8 = 17;
    /// `+ UNBOUNDED_SEQUENCE`: `T[]`.
    pub const UNBOUNDED_SEQUENCE: u8 = 144;
}

/// One field: name, type id, nested type name ("" for none).
type Field = (&'static str, u8, &'static str);

/// Every type description known here, by ROS 2 type name.
const TYPES: &[(&str, &[Field])] = {
    use field::*;
    &[
        (
            "builtin_interfaces/msg/Time",
            &[("sec", INT32, ""), ("nanosec", UINT32, "")],
        ),
        (
            "std_msgs/msg/Header",
            &[
                ("stamp", NESTED, "builtin_interfaces/msg/Time"),
                ("frame_id", STRING, ""),
            ],
        ),
        (
            "geometry_msgs/msg/Point",
            &[("x", DOUBLE, ""), ("y", DOUBLE, ""), ("z", DOUBLE, "")],
        ),
        (
            "geometry_msgs/msg/Vector3",
            &[("x", DOUBLE, ""), ("y", DOUBLE, ""), ("z", DOUBLE, "")],
        ),
        (
            "geometry_msgs/msg/Wrench",
            &[
                ("force", NESTED, "geometry_msgs/msg/Vector3"),
                ("torque", NESTED, "geometry_msgs/msg/Vector3"),
            ],
        ),
        (
            "geometry_msgs/msg/WrenchStamped",
            &[
                ("header", NESTED, "std_msgs/msg/Header"),
                ("wrench", NESTED, "geometry_msgs/msg/Wrench"),
            ],
        ),
        (
            "geometry_msgs/msg/PointStamped",
            &[
                ("header", NESTED, "std_msgs/msg/Header"),
                ("point", NESTED, "geometry_msgs/msg/Point"),
            ],
        ),
        (
            "sensor_msgs/msg/JointState",
            &[
                ("header", NESTED, "std_msgs/msg/Header"),
                ("name", STRING + UNBOUNDED_SEQUENCE, ""),
                ("position", DOUBLE + UNBOUNDED_SEQUENCE, ""),
                ("velocity", DOUBLE + UNBOUNDED_SEQUENCE, ""),
                ("effort", DOUBLE + UNBOUNDED_SEQUENCE, ""),
            ],
        ),
    ]
};

fn fields(name: &str) -> Option<&'static [Field]> {
    TYPES.iter().find(|(n, _)| *n == name).map(|(_, f)| *f)
}

fn individual(out: &mut String, name: &str, fields: &[Field]) {
    out.push_str("{\"type_name\": \"");
    out.push_str(name);
    out.push_str("\", \"fields\": [");
    for (i, (fname, id, nested)) in fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        out.push_str(&format!(
            "{{\"name\": \"{fname}\", \"type\": {{\"type_id\": {id}, \"capacity\": 0, \
             \"string_capacity\": 0, \"nested_type_name\": \"{nested}\"}}}}"
        ));
    }
    out.push_str("]}");
}

/// The hashed text of `name`'s description (`None`: a type not known here).
pub fn description_json(name: &str) -> Option<String> {
    let top = fields(name)?;
    let mut refs = std::collections::BTreeSet::new();
    let mut queue: Vec<&str> = top.iter().map(|f| f.2).filter(|n| !n.is_empty()).collect();
    while let Some(n) = queue.pop() {
        if refs.insert(n) {
            queue.extend(fields(n)?.iter().map(|f| f.2).filter(|n| !n.is_empty()));
        }
    }
    let mut out = String::from("{\"type_description\": ");
    individual(&mut out, name, top);
    out.push_str(", \"referenced_type_descriptions\": [");
    for (i, r) in refs.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        individual(&mut out, r, fields(r)?);
    }
    out.push_str("]}");
    Some(out)
}

/// `RIHS01_<sha256 hex>` of `name` (`None`: a type not known here).
pub fn type_hash(name: &str) -> Option<String> {
    let text = description_json(name)?;
    let digest = sha2_const_stable::Sha256::new()
        .update(text.as_bytes())
        .finalize();
    let mut s = String::from("RIHS01_");
    for b in digest {
        s.push_str(&format!("{b:02x}"));
    }
    Some(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hashes ROS 2 itself generated (the `*__EXPECTED_HASH` constants of rosidl's generated C,
    /// and the key of a `/joint_states` publisher seen on an rmw_zenoh graph): an oracle
    /// independent of the code above.
    #[test]
    fn the_hashes_are_those_ros2_generates() {
        for (name, want) in [
            (
                "builtin_interfaces/msg/Time",
                "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
            ),
            (
                "std_msgs/msg/Header",
                "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
            ),
            (
                "geometry_msgs/msg/Point",
                "RIHS01_6963084842a9b04494d6b2941d11444708d892da2f4b09843b9c43f42a7f6881",
            ),
            (
                "sensor_msgs/msg/JointState",
                "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
            ),
        ] {
            assert_eq!(type_hash(name).as_deref(), Some(want), "{name}");
        }
        // geometry_msgs/msg/Vector3 as far as the generated C quoted it.
        let v3 = type_hash("geometry_msgs/msg/Vector3").expect("known");
        assert!(
            v3.starts_with("RIHS01_cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a6"),
            "{v3}"
        );
    }

    #[test]
    fn the_types_the_bridge_publishes_have_hashes() {
        for t in [
            "geometry_msgs/msg/WrenchStamped",
            "geometry_msgs/msg/PointStamped",
        ] {
            let h = type_hash(t).expect("known");
            assert_eq!(h.len(), 7 + 64, "{h}");
        }
        assert_eq!(type_hash("nope/msg/Nope"), None);
    }
}
