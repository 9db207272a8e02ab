//! [`BridgeConfig`]: what the bridge publishes, at which rates, in which encodings; whether
//! goals may come in; the Zenoh endpoints. Loaded strictly from TOML (unknown keys are errors)
//! and checked before anything opens; every error names the file, the key and why
//! (`config/bridge/default.toml: publish[1].rate_hz: must be finite and >= 0, got -1`).
//!
//! Security by default: the Zenoh session listens and connects on 127.0.0.1 only, multicast
//! scouting is off, and no remote write is taken (`[goals] enabled = false`). Access control and
//! TLS are Zenoh's own: a Zenoh configuration file named by `[zenoh] config` (see
//! `config/bridge/zenoh-acl.json5` and `config/bridge/zenoh-tls.json5`).

use crate::ros2::msgs::RosType;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use touchplan_ipc::MAX_BRIDGE_KEYS;
use touchplan_ipc::registry::{self, TopicInfo};

/// The whole configuration file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeConfig {
    /// The Zenoh session.
    #[serde(default)]
    pub zenoh: ZenohConfig,
    /// ROS 2 (rmw_zenoh) naming.
    #[serde(default)]
    pub ros2: Ros2Config,
    /// How often the stage thread drains its iceoryx2 subscribers (us).
    #[serde(default = "default_poll_us")]
    pub poll_us: u64,
    /// The outputs, one per topic.
    #[serde(default)]
    pub publish: Vec<PublishConfig>,
    /// Goals from the network.
    #[serde(default)]
    pub goals: GoalsConfig,
}

fn default_poll_us() -> u64 {
    1000
}

/// `[zenoh]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohConfig {
    /// `peer`, `client` or `router`.
    pub mode: String,
    /// Endpoints to listen on (`tcp/127.0.0.1:7448`, `tls/...`).
    pub listen: Vec<String>,
    /// Endpoints to connect to (a router such as `rmw_zenohd` at `tcp/127.0.0.1:7447`).
    pub connect: Vec<String>,
    /// Multicast scouting (discovers peers on the LAN): off unless asked for.
    pub multicast_scouting: bool,
    /// A Zenoh configuration file (JSON5) applied first: access control, TLS, anything Zenoh
    /// has; the keys above override it. Relative paths: to this configuration file.
    pub config: Option<PathBuf>,
    /// Express publications (no batching: lower latency, more packets).
    pub express: bool,
    /// When a peer does not keep up: `block` (the network thread waits for Zenoh's queue; the
    /// bridge drops at its own queue and counts it, until Zenoh closes the stalled link) or
    /// `drop` (Zenoh drops for that peer alone, others unaffected; those drops are Zenoh's and
    /// not counted).
    pub congestion: String,
}

impl Default for ZenohConfig {
    fn default() -> Self {
        Self {
            mode: "peer".into(),
            listen: vec!["tcp/127.0.0.1:7448".into()],
            connect: Vec::new(),
            multicast_scouting: false,
            config: None,
            express: true,
            congestion: "block".into(),
        }
    }
}

/// `[ros2]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2Config {
    /// The ROS 2 domain id (`ROS_DOMAIN_ID`), 0..=232.
    pub domain_id: u32,
    /// The ROS 2 node name the bridge appears as.
    pub node: String,
    /// Its namespace (`/`: none).
    pub namespace: String,
    /// `header.frame_id` of every message (the robot's base frame).
    pub frame_id: String,
    /// The robot model the joint names come from (relative: to the configuration base, like
    /// the shipped files: `config/robot/crops9.urdf`).
    pub urdf: Option<PathBuf>,
    /// The joint names, in chain order (instead of the URDF's).
    pub joint_names: Vec<String>,
    /// The URDF chain's base link.
    pub base_link: String,
    /// The URDF chain's tip link.
    pub tip_link: String,
}

impl Default for Ros2Config {
    fn default() -> Self {
        Self {
            domain_id: 0,
            node: "touchplan_bridge".into(),
            namespace: "/".into(),
            frame_id: "base_link".into(),
            urdf: None,
            joint_names: Vec::new(),
            base_link: "base_link".into(),
            tip_link: "tool0".into(),
        }
    }
}

/// One `[[publish]]` entry: a topic of the registry, out on Zenoh.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PublishConfig {
    /// The registry topic (`joint_state`, `ethercat/joint_state`, `JOINT_STATE`).
    pub topic: String,
    /// JSON on `touchplan/<namespace>/<area>/<name>`.
    #[serde(default = "yes")]
    pub json: bool,
    /// A ROS 2 topic name (`/joint_states`): CDR on the rmw_zenoh key of the type that fits
    /// the topic (joint_state: `sensor_msgs/msg/JointState`; contact_force:
    /// `geometry_msgs/msg/WrenchStamped`; planner_status: `geometry_msgs/msg/PointStamped` of
    /// the tip).
    pub ros2: Option<String>,
    /// At most this many samples per second (0 = every sample: full rate).
    #[serde(default)]
    pub rate_hz: f64,
    /// Samples that may wait for the network (then they are dropped, counted).
    #[serde(default = "default_queue")]
    pub queue: usize,
    /// contact_force: the contact module (index in the sample) the wrench is of.
    #[serde(default)]
    pub contact: usize,
}

fn yes() -> bool {
    true
}

fn default_queue() -> usize {
    64
}

/// `[goals]`: task goals from the network.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GoalsConfig {
    /// Remote writes are refused unless this is true.
    pub enabled: bool,
    /// `TaskGoal` JSON on `touchplan/<namespace>/planner/goal`.
    pub json: bool,
    /// A ROS 2 topic of `geometry_msgs/msg/PointStamped` goals (one way-point each).
    pub ros2: Option<String>,
    /// `max_speed` of a goal from a ROS 2 point (m/s; 0 = the planner's default).
    pub max_speed: f64,
    /// An acknowledgement says `timeout` when the planner answered nothing in this time (s).
    pub ack_timeout_s: f64,
    /// Goals that may wait for the stage thread (then refused as busy).
    pub queue: usize,
}

impl Default for GoalsConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            json: true,
            ros2: None,
            max_speed: 0.0,
            ack_timeout_s: 2.0,
            queue: 8,
        }
    }
}

/// A configuration that cannot be used: the file, the key and why.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Read {
        /// The file.
        file: String,
        /// Why.
        source: std::io::Error,
    },
    /// Not TOML, a wrong type or an unknown key.
    #[error("{file}: {key}: {reason}")]
    Parse {
        /// The file.
        file: String,
        /// The key (`(syntax)` for a syntax error).
        key: String,
        /// Why.
        reason: String,
    },
    /// A value that cannot be used.
    #[error("{file}: {key}: {reason}")]
    Invalid {
        /// The file.
        file: String,
        /// The key.
        key: String,
        /// Why.
        reason: String,
    },
}

/// One output after checking: the topic, its encodings and its rate.
#[derive(Debug, Clone)]
pub struct Output {
    /// The registry topic.
    pub topic: &'static TopicInfo,
    /// JSON on the plain key.
    pub json: bool,
    /// The ROS 2 topic and type.
    pub ros2: Option<(String, RosType)>,
    /// Minimum time between two forwarded samples (ns; 0 = every sample).
    pub period_ns: u64,
    /// The rate as configured (Hz).
    pub rate_hz: f64,
    /// Queue capacity.
    pub queue: usize,
    /// contact_force: which contact.
    pub contact: usize,
}

impl Output {
    /// How many keys it publishes on.
    pub fn key_count(&self) -> usize {
        usize::from(self.json) + usize::from(self.ros2.is_some())
    }
}

impl BridgeConfig {
    /// Reads and checks `path`.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: file.clone(),
            source,
        })?;
        let mut c = Self::from_toml(&text, &file)?;
        if let Some(z) = &c.zenoh.config
            && z.is_relative()
        {
            let dir = path.parent().unwrap_or(Path::new("."));
            c.zenoh.config = Some(dir.join(z));
        }
        Ok(c)
    }

    /// Parses and checks a configuration text (`file` names it in errors).
    pub fn from_toml(text: &str, file: &str) -> Result<Self, ConfigError> {
        let de = toml::Deserializer::parse(text).map_err(|e| ConfigError::Parse {
            file: file.into(),
            key: "(syntax)".into(),
            reason: e.to_string(),
        })?;
        let c: Self = serde_path_to_error::deserialize(de).map_err(|e| {
            let key = e.path().to_string();
            ConfigError::Parse {
                file: file.into(),
                key: if key == "." {
                    "(top level)".into()
                } else {
                    key
                },
                reason: e.into_inner().message().to_string(),
            }
        })?;
        c.outputs(file)?;
        c.check(file)?;
        Ok(c)
    }

    fn check(&self, file: &str) -> Result<(), ConfigError> {
        let bad = |key: &str, reason: String| ConfigError::Invalid {
            file: file.into(),
            key: key.into(),
            reason,
        };
        if !matches!(self.zenoh.mode.as_str(), "peer" | "client" | "router") {
            return Err(bad(
                "zenoh.mode",
                format!("must be peer, client or router, got {:?}", self.zenoh.mode),
            ));
        }
        if !matches!(self.zenoh.congestion.as_str(), "block" | "drop") {
            return Err(bad(
                "zenoh.congestion",
                format!("must be block or drop, got {:?}", self.zenoh.congestion),
            ));
        }
        for (k, list) in [
            ("zenoh.listen", &self.zenoh.listen),
            ("zenoh.connect", &self.zenoh.connect),
        ] {
            for (i, e) in list.iter().enumerate() {
                if let Err(err) = e.parse::<zenoh::config::EndPoint>() {
                    return Err(bad(&format!("{k}[{i}]"), format!("{e:?}: {err}")));
                }
            }
        }
        if !(1..=1_000_000).contains(&self.poll_us) {
            return Err(bad(
                "poll_us",
                format!("must be 1..=1000000, got {}", self.poll_us),
            ));
        }
        if self.ros2.domain_id > 232 {
            return Err(bad(
                "ros2.domain_id",
                format!("must be 0..=232, got {}", self.ros2.domain_id),
            ));
        }
        if let Err(e) = crate::ros2::rmw::check_node_name(&self.ros2.node) {
            return Err(bad("ros2.node", e));
        }
        if let Err(e) = crate::ros2::rmw::check_namespace(&self.ros2.namespace) {
            return Err(bad("ros2.namespace", e));
        }
        if self.ros2.frame_id.is_empty() {
            return Err(bad("ros2.frame_id", "must not be empty".into()));
        }
        let g = &self.goals;
        if let Some(t) = &g.ros2
            && let Err(e) = crate::ros2::rmw::check_topic_name(t)
        {
            return Err(bad("goals.ros2", e));
        }
        if !(g.max_speed.is_finite() && g.max_speed >= 0.0) {
            return Err(bad(
                "goals.max_speed",
                format!("must be finite and >= 0, got {}", g.max_speed),
            ));
        }
        if !(g.ack_timeout_s.is_finite() && g.ack_timeout_s > 0.0) {
            return Err(bad(
                "goals.ack_timeout_s",
                format!("must be finite and > 0, got {}", g.ack_timeout_s),
            ));
        }
        if !(1..=1024).contains(&g.queue) {
            return Err(bad(
                "goals.queue",
                format!("must be 1..=1024, got {}", g.queue),
            ));
        }
        if g.enabled && !g.json && g.ros2.is_none() {
            return Err(bad(
                "goals",
                "enabled, but neither json nor ros2 is on: no goal could come in".into(),
            ));
        }
        Ok(())
    }

    /// The checked outputs, in file order.
    pub fn outputs(&self, file: &str) -> Result<Vec<Output>, ConfigError> {
        let bad = |i: usize, key: &str, reason: String| ConfigError::Invalid {
            file: file.into(),
            key: format!("publish[{i}].{key}"),
            reason,
        };
        let mut out: Vec<Output> = Vec::new();
        let mut keys = 0;
        for (i, p) in self.publish.iter().enumerate() {
            let topic = registry::find(&p.topic).ok_or_else(|| {
                let names: Vec<&str> = registry::TOPICS.iter().map(|t| t.key).collect();
                bad(
                    i,
                    "topic",
                    format!(
                        "no topic {:?} in the registry (topics: {})",
                        p.topic,
                        names.join(", ")
                    ),
                )
            })?;
            if out.iter().any(|o| std::ptr::eq(o.topic, topic)) {
                return Err(bad(
                    i,
                    "topic",
                    format!("{} is published by an earlier entry already", topic.key),
                ));
            }
            let ros2 = match &p.ros2 {
                None => None,
                Some(name) => {
                    crate::ros2::rmw::check_topic_name(name).map_err(|e| bad(i, "ros2", e))?;
                    let ty = RosType::for_topic(topic).ok_or_else(|| {
                        bad(
                            i,
                            "ros2",
                            format!(
                                "no ROS 2 type fits {} (ROS 2 output exists for joint_state, \
                                 contact_force and planner_status)",
                                topic.key
                            ),
                        )
                    })?;
                    Some((name.clone(), ty))
                }
            };
            if !p.json && ros2.is_none() {
                return Err(bad(
                    i,
                    "json",
                    "false and no ros2 topic: the entry publishes nothing".into(),
                ));
            }
            if !(p.rate_hz.is_finite() && p.rate_hz >= 0.0) {
                return Err(bad(
                    i,
                    "rate_hz",
                    format!("must be finite and >= 0, got {}", p.rate_hz),
                ));
            }
            if !(1..=4096).contains(&p.queue) {
                return Err(bad(
                    i,
                    "queue",
                    format!("must be 1..=4096, got {}", p.queue),
                ));
            }
            if p.contact >= touchplan_ipc::MAX_CONTACTS {
                return Err(bad(
                    i,
                    "contact",
                    format!(
                        "must be below {}, got {}",
                        touchplan_ipc::MAX_CONTACTS,
                        p.contact
                    ),
                ));
            }
            let o = Output {
                topic,
                json: p.json,
                ros2,
                period_ns: if p.rate_hz > 0.0 {
                    (1e9 / p.rate_hz).round() as u64
                } else {
                    0
                },
                rate_hz: p.rate_hz,
                queue: p.queue,
                contact: p.contact,
            };
            keys += o.key_count();
            if keys > MAX_BRIDGE_KEYS {
                return Err(bad(
                    i,
                    "topic",
                    format!(
                        "more than {MAX_BRIDGE_KEYS} keys (json and ros2 count one each): \
                         run a second bridge or publish fewer"
                    ),
                ));
            }
            out.push(o);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        BridgeConfig::from_toml(text, "t.toml")
            .expect_err("must be refused")
            .to_string()
    }

    #[test]
    fn the_defaults_listen_on_localhost_and_take_no_remote_write() {
        let c = BridgeConfig::from_toml("", "t.toml").expect("empty is valid");
        assert_eq!(c.zenoh.listen, ["tcp/127.0.0.1:7448"]);
        assert!(c.zenoh.connect.is_empty());
        assert!(!c.zenoh.multicast_scouting);
        assert!(!c.goals.enabled);
        assert!(c.publish.is_empty());
    }

    #[test]
    fn the_shipped_configuration_loads_and_stays_on_localhost() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/bridge/default.toml");
        let c = BridgeConfig::from_file(&p).unwrap_or_else(|e| panic!("{e}"));
        let outputs = c.outputs("default.toml").unwrap_or_else(|e| panic!("{e}"));
        assert!(!outputs.is_empty());
        assert!(
            c.zenoh
                .listen
                .iter()
                .all(|e| e.starts_with("tcp/127.0.0.1:"))
        );
        assert!(c.zenoh.connect.is_empty());
        assert!(!c.zenoh.multicast_scouting);
        assert!(!c.goals.enabled, "remote goals must be off by default");
    }

    #[test]
    fn errors_name_the_file_the_key_and_the_reason() {
        let e = err("[[publish]]\ntopic = \"nope\"\n");
        assert!(
            e.contains("t.toml") && e.contains("publish[0].topic") && e.contains("joint_state"),
            "{e}"
        );
        let e = err("[[publish]]\ntopic = \"joint_state\"\nrate_hz = -1\n");
        assert!(e.contains("publish[0].rate_hz") && e.contains("-1"), "{e}");
        let e = err("[[publish]]\ntopic = \"tactile\"\nros2 = \"/tactile\"\n");
        assert!(
            e.contains("publish[0].ros2") && e.contains("no ROS 2 type"),
            "{e}"
        );
        let e = err("[zenoh]\nlisten = [\"carrier-pigeon\"]\n");
        assert!(e.contains("zenoh.listen[0]"), "{e}");
        let e = err("[zenoh]\nmode = \"hub\"\n");
        assert!(e.contains("zenoh.mode"), "{e}");
        let e = err("[goals]\nenabeld = true\n");
        assert!(e.contains("goals") && e.contains("enabeld"), "{e}");
        let e = err("[goals]\nros2 = \"no spaces allowed\"\n");
        assert!(e.contains("goals.ros2"), "{e}");
        let e = err("[[publish]]\ntopic = \"joint_state\"\n[[publish]]\ntopic = \"JOINT_STATE\"\n");
        assert!(
            e.contains("publish[1].topic") && e.contains("earlier"),
            "{e}"
        );
        let e = err("[[publish]]\ntopic = \"joint_state\"\njson = false\n");
        assert!(e.contains("publish[0].json"), "{e}");
        let e = err("poll_us = 0\n");
        assert!(e.contains("poll_us"), "{e}");
        let e = err("[ros2]\ndomain_id = 300\n");
        assert!(e.contains("ros2.domain_id"), "{e}");
    }

    #[test]
    fn more_keys_than_the_status_holds_are_refused() {
        let names = [
            "joint_state",
            "contact_force",
            "planner_status",
            "tactile",
            "task_goal",
            "active_goal",
            "relay_state",
        ];
        let mut t = String::new();
        for (i, n) in names.iter().enumerate() {
            t.push_str(&format!("[[publish]]\ntopic = \"{n}\"\n"));
            if i < 2 {
                t.push_str(&format!("ros2 = \"/t{i}\"\n"));
            }
        }
        let e = err(&t);
        assert!(
            e.contains("publish[6].topic") && e.contains("more than 8"),
            "{e}"
        );
    }

    #[test]
    fn rates_become_periods() {
        let c = BridgeConfig::from_toml(
            "[[publish]]\ntopic = \"joint_state\"\nrate_hz = 100\nros2 = \"/joint_states\"\n\
             [[publish]]\ntopic = \"contact_force\"\n",
            "t.toml",
        )
        .expect("valid");
        let o = c.outputs("t.toml").expect("outputs");
        assert_eq!(o[0].period_ns, 10_000_000);
        assert_eq!(o[0].key_count(), 2);
        assert_eq!(o[1].period_ns, 0);
        assert_eq!(o[1].key_count(), 1);
    }
}
