//! The Zenoh key expressions, liveliness tokens and attachments of rmw_zenoh, so that a ROS 2
//! node on rmw_zenoh reads what the bridge publishes and sees it in its graph.
//!
//! The format followed is that of **rmw_zenoh_cpp 0.2.9** (ROS 2 Jazzy, 2025-11-12; the
//! same in Kilted and Rolling since): see `docs/bridge.md`.
//!
//! - Data: `<domain_id>/<topic without its leading and trailing '/'>/<dds type>/<type hash>`,
//!   e.g. `0/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_a13e...`; the payload is
//!   the CDR message.
//! - Liveliness tokens, every `/` inside a field replaced by `%`:
//!   `@ros2_lv/<domain_id>/<zenoh id>/<node id>/<entity id>/<kind>/<enclave>/<namespace>/<node>`
//!   for the node (`NN`, entity id = node id), and for a publisher (`MP`) or subscription (`MS`)
//!   `.../<node>/<topic>/<dds type>/<type hash>/<qos>`.
//! - QoS in a token: `<reliability>:<durability>:<history>,<depth>:<deadline s>,<ns>:<lifespan
//!   s>,<ns>:<liveliness>,<lease s>,<ns>`, each left empty where it equals rmw_zenoh's default
//!   (reliable, volatile, keep last 42, infinite deadline, lifespan and lease, automatic).
//! - Attachment of every publication (Zenoh's serialization): `int64` sequence number,
//!   `int64` source timestamp (wall clock, ns), the 16-byte publisher GID as a sequence
//!   (LEB128 length 16, then the bytes).

use super::msgs::RosType;

/// The admin space of the liveliness tokens.
pub const ADMIN_SPACE: &str = "@ros2_lv";

/// `/` inside a token's field becomes this.
const SLASH_REPLACEMENT: char = '%';

/// The kind of a graph entity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntityKind {
    /// A node.
    Node,
    /// A publisher.
    Publisher,
    /// A subscription.
    Subscription,
}

impl EntityKind {
    fn as_str(self) -> &'static str {
        match self {
            Self::Node => "NN",
            Self::Publisher => "MP",
            Self::Subscription => "MS",
        }
    }
}

/// `/` -> `%`.
pub fn mangle(s: &str) -> String {
    s.replace('/', &SLASH_REPLACEMENT.to_string())
}

fn strip_slashes(s: &str) -> &str {
    let s = s.strip_prefix('/').unwrap_or(s);
    s.strip_suffix('/').unwrap_or(s)
}

/// A ROS 2 topic name: absolute (`/a/b`), or relative to the node's namespace.
pub fn check_topic_name(name: &str) -> Result<(), String> {
    let body = name.strip_prefix('/').unwrap_or(name);
    if body.is_empty() {
        return Err(format!("{name:?}: a topic needs a name"));
    }
    for token in body.split('/') {
        check_token(token).map_err(|e| format!("{name:?}: {e}"))?;
    }
    Ok(())
}

/// A ROS 2 node name: one token.
pub fn check_node_name(name: &str) -> Result<(), String> {
    check_token(name).map_err(|e| format!("{name:?}: {e}"))
}

/// A ROS 2 namespace: `/` or `/a/b`.
pub fn check_namespace(ns: &str) -> Result<(), String> {
    if ns == "/" {
        return Ok(());
    }
    let Some(body) = ns.strip_prefix('/') else {
        return Err(format!("{ns:?}: a namespace starts with '/'"));
    };
    for token in body.split('/') {
        check_token(token).map_err(|e| format!("{ns:?}: {e}"))?;
    }
    Ok(())
}

fn check_token(t: &str) -> Result<(), String> {
    let mut chars = t.chars();
    match chars.next() {
        None => return Err("an empty name part ('//' or a trailing '/')".into()),
        Some(c) if c.is_ascii_digit() => {
            return Err(format!("{t:?} starts with a digit"));
        }
        _ => {}
    }
    if let Some(c) = t
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_'))
    {
        return Err(format!(
            "{c:?} in {t:?}: ROS 2 names have letters, digits and '_'"
        ));
    }
    Ok(())
}

/// The fully qualified name of `topic` for a node in `namespace` (a relative topic is in it).
pub fn qualify(namespace: &str, topic: &str) -> String {
    if topic.starts_with('/') {
        topic.to_string()
    } else if namespace == "/" {
        format!("/{topic}")
    } else {
        format!("{namespace}/{topic}")
    }
}

/// The QoS field of a token: reliable, volatile, keep last `depth`, the rest default.
pub fn qos_field(depth: u32) -> String {
    let d = if depth == 42 {
        String::new()
    } else {
        depth.to_string()
    };
    format!("::,{d}:,:,:,,")
}

/// Where one ROS 2 publisher or subscription of the bridge lives in Zenoh.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RosEndpoint {
    /// The data key expression.
    pub key: String,
    /// The liveliness token's key expression.
    pub token: String,
}

/// The graph identity of the bridge's ROS 2 node.
#[derive(Debug, Clone)]
pub struct RosNode {
    /// Domain id.
    pub domain_id: u32,
    /// The Zenoh session id (its `Display` form, as rmw_zenoh writes it).
    pub zid: String,
    /// Node id in this session.
    pub node_id: u32,
    /// Namespace (`/`).
    pub namespace: String,
    /// Node name.
    pub name: String,
    /// Enclave (`/`).
    pub enclave: String,
}

impl RosNode {
    /// The node's token.
    pub fn token(&self) -> String {
        format!(
            "{ADMIN_SPACE}/{}/{}/{}/{}/{}/{}/{}/{}",
            self.domain_id,
            self.zid,
            self.node_id,
            self.node_id,
            EntityKind::Node.as_str(),
            mangle(&self.enclave),
            mangle(&self.namespace),
            mangle(&self.name)
        )
    }

    /// The key and token of a publisher or subscription (entity `id`) of `ty` on `topic`.
    pub fn endpoint(
        &self,
        kind: EntityKind,
        id: u32,
        topic: &str,
        ty: RosType,
        type_hash: &str,
        depth: u32,
    ) -> RosEndpoint {
        let fq = qualify(&self.namespace, topic);
        let dds = ty.dds_name();
        RosEndpoint {
            key: format!(
                "{}/{}/{dds}/{type_hash}",
                self.domain_id,
                strip_slashes(&fq)
            ),
            token: format!(
                "{ADMIN_SPACE}/{}/{}/{}/{id}/{}/{}/{}/{}/{}/{}/{}/{}",
                self.domain_id,
                self.zid,
                self.node_id,
                kind.as_str(),
                mangle(&self.enclave),
                mangle(&self.namespace),
                mangle(&self.name),
                mangle(&fq),
                mangle(&dds),
                mangle(type_hash),
                qos_field(depth)
            ),
        }
    }
}

/// The 16-byte GID of an entity: XXH3-128 of its liveliness token (low 64 bits first), as
/// rmw_zenoh derives it.
pub fn gid(token: &str) -> [u8; 16] {
    let h = twox_hash::XxHash3_128::oneshot(token.as_bytes());
    let mut g = [0u8; 16];
    g[..8].copy_from_slice(&(h as u64).to_le_bytes());
    g[8..].copy_from_slice(&((h >> 64) as u64).to_le_bytes());
    g
}

/// The attachment of one publication.
pub fn attachment(seq: i64, wall_ns: i64, gid: &[u8; 16]) -> [u8; 33] {
    let mut a = [0u8; 33];
    a[..8].copy_from_slice(&seq.to_le_bytes());
    a[8..16].copy_from_slice(&wall_ns.to_le_bytes());
    a[16] = 16; // LEB128 of the sequence length
    a[17..].copy_from_slice(gid);
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node() -> RosNode {
        RosNode {
            domain_id: 0,
            zid: "9c4c3b5e0f".into(),
            node_id: 0,
            namespace: "/".into(),
            name: "touchplan_bridge".into(),
            enclave: "/".into(),
        }
    }

    #[test]
    fn keys_and_tokens_have_rmw_zenohs_form() {
        let n = node();
        assert_eq!(
            n.token(),
            "@ros2_lv/0/9c4c3b5e0f/0/0/NN/%/%/touchplan_bridge"
        );
        let hash = "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e";
        let e = n.endpoint(
            EntityKind::Publisher,
            1,
            "/joint_states",
            RosType::JointState,
            hash,
            10,
        );
        assert_eq!(
            e.key,
            format!("0/joint_states/sensor_msgs::msg::dds_::JointState_/{hash}")
        );
        assert_eq!(
            e.token,
            format!(
                "@ros2_lv/0/9c4c3b5e0f/0/1/MP/%/%/touchplan_bridge/%joint_states/\
                 sensor_msgs::msg::dds_::JointState_/{hash}/::,10:,:,:,,"
            )
        );
        // A node in a namespace, a relative topic, a subscription.
        let mut n = node();
        n.namespace = "/robot1".into();
        n.domain_id = 7;
        let e = n.endpoint(
            EntityKind::Subscription,
            3,
            "goal",
            RosType::PointStamped,
            "RIHS01_x",
            42,
        );
        assert_eq!(
            e.key,
            "7/robot1/goal/geometry_msgs::msg::dds_::PointStamped_/RIHS01_x"
        );
        assert!(
            e.token
                .ends_with("/MS/%/%robot1/touchplan_bridge/%robot1%goal/geometry_msgs::msg::dds_::PointStamped_/RIHS01_x/::,:,:,:,,"),
            "{}",
            e.token
        );
    }

    #[test]
    fn the_attachment_is_zenoh_serialized() {
        let a = attachment(5, -2, &[7; 16]);
        assert_eq!(&a[..8], &5i64.to_le_bytes());
        assert_eq!(&a[8..16], &(-2i64).to_le_bytes());
        assert_eq!(a[16], 0x10);
        assert_eq!(&a[17..], &[7; 16]);
    }

    #[test]
    fn the_gid_is_xxh3_128_of_the_token() {
        // XXH3-128 of the empty input (seed 0), from the xxHash reference test vectors.
        let g = gid("");
        let low = u64::from_le_bytes(g[..8].try_into().expect("8"));
        let high = u64::from_le_bytes(g[8..].try_into().expect("8"));
        assert_eq!((high, low), (0x99aa06d3014798d8, 0x6001c324468d497f));
        assert_ne!(gid("a"), gid("b"));
    }

    #[test]
    fn names_are_checked() {
        assert!(check_topic_name("/joint_states").is_ok());
        assert!(check_topic_name("touchplan/tip").is_ok());
        for bad in ["", "/", "//a", "/a/", "/1a", "/a b", "/a-b"] {
            assert!(check_topic_name(bad).is_err(), "{bad:?}");
        }
        assert!(check_namespace("/").is_ok());
        assert!(check_namespace("/robot1").is_ok());
        assert!(check_namespace("robot1").is_err());
        assert!(check_node_name("touchplan_bridge").is_ok());
        assert!(check_node_name("a/b").is_err());
        assert_eq!(qualify("/", "tip"), "/tip");
        assert_eq!(qualify("/r", "tip"), "/r/tip");
        assert_eq!(qualify("/r", "/tip"), "/tip");
    }
}
