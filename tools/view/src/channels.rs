//! The channels the view advertises: one per registry topic (topic = the service name below
//! the namespace, as in a recording, so one Foxglove layout serves both; schema = the
//! registry's JSON schema named by the iceoryx2 type name; messages = the registry's JSON form)
//! and, with a robot model, three derived from it:
//!
//! - `/tf`: `foxglove.FrameTransforms` from forward kinematics of each joint state forwarded
//!   (the recorder's [`touchplan_record::tf`], one transform per URDF joint);
//! - `/joint_states`: positions and velocities with the joint names;
//! - `/robot_description`: the URDF text (`{"data": ...}`), sent to every new subscriber;
//! - `/scene`: contact force arrows, task line, goal and status text ([`crate::scene`]).
//!
//! Channel ids are fixed: registry topic `i` is `i + 1`, the derived ones follow.

use crate::protocol::Channel;
use serde_json::{Value, json};
use touchplan_ipc::registry::{TOPICS, TopicInfo};
use touchplan_ipc::{JointState, Namespace};
use touchplan_record::context::Robot;

/// The frame-transforms topic.
pub const TF_TOPIC: &str = touchplan_record::tf::TOPIC;
/// The named joint states topic.
pub const JOINT_STATES_TOPIC: &str = "/joint_states";
/// The URDF topic (as in a recording).
pub const ROBOT_DESCRIPTION_TOPIC: &str = touchplan_record::context::URDF_TOPIC;
/// The schema name of `/joint_states`.
pub const JOINT_STATES_SCHEMA: &str = "touchplan.NamedJointState";
/// The schema name of `/robot_description` (ROS's string message: `data`).
pub const ROBOT_DESCRIPTION_SCHEMA: &str = touchplan_record::context::URDF_SCHEMA_NAME;

/// Every advertised channel and the derived channels' ids.
#[derive(Debug, Clone)]
pub struct ChannelTable {
    /// In id order.
    pub channels: Vec<Channel>,
    /// `/tf` (with a robot model).
    pub tf: Option<u32>,
    /// `/joint_states` (with a robot model).
    pub joint_states: Option<u32>,
    /// `/robot_description` (with a robot model).
    pub robot_description: Option<u32>,
    /// `/scene` (with a robot model).
    pub scene: Option<u32>,
}

/// The channel id of registry topic `t`.
pub fn topic_channel(t: &'static TopicInfo) -> u32 {
    t.index() as u32 + 1
}

fn json_channel(id: u32, topic: &str, schema_name: &str, schema: &Value) -> Channel {
    Channel {
        id,
        topic: topic.to_string(),
        encoding: "json",
        schema_name: schema_name.to_string(),
        schema: schema.to_string(),
        schema_encoding: "jsonschema",
    }
}

impl ChannelTable {
    /// The table for `robot` (None: the registry topics only).
    pub fn new(robot: Option<&Robot>) -> Self {
        let mut channels: Vec<Channel> = TOPICS
            .iter()
            .map(|t| {
                let mut schema = t.schema();
                if let (true, Some(r), Some(m)) =
                    (t.is::<JointState>(), robot, schema.as_object_mut())
                {
                    m.insert(
                        "$comment".into(),
                        json!(format!("joints in order: {}", r.joint_names.join(", "))),
                    );
                }
                json_channel(topic_channel(t), t.suffix, t.type_name, &schema)
            })
            .collect();
        let mut table = Self {
            channels: Vec::new(),
            tf: None,
            joint_states: None,
            robot_description: None,
            scene: None,
        };
        if robot.is_some() {
            let mut next = channels.len() as u32 + 1;
            let mut add = |topic: &str, name: &str, schema: Value| {
                channels.push(json_channel(next, topic, name, &schema));
                next += 1;
                next - 1
            };
            table.tf = Some(add(
                TF_TOPIC,
                touchplan_record::tf::SCHEMA_NAME,
                touchplan_record::tf::schema(),
            ));
            table.joint_states = Some(add(
                JOINT_STATES_TOPIC,
                JOINT_STATES_SCHEMA,
                joint_states_schema(),
            ));
            table.robot_description = Some(add(
                ROBOT_DESCRIPTION_TOPIC,
                ROBOT_DESCRIPTION_SCHEMA,
                touchplan_record::context::urdf_schema(),
            ));
            table.scene = Some(add(
                crate::scene::TOPIC,
                crate::scene::SCHEMA_NAME,
                crate::scene::schema(),
            ));
        }
        table.channels = channels;
        table
    }

    /// How many channels (ids run 1..=len).
    pub fn len(&self) -> usize {
        self.channels.len()
    }

    /// Whether there are none (never: the registry has topics).
    pub fn is_empty(&self) -> bool {
        self.channels.is_empty()
    }

    /// The metadata of `serverInfo`: the namespace and, with a robot model, the joint names.
    pub fn metadata(ns: &Namespace, robot: Option<&Robot>) -> Value {
        let mut m = json!({"namespace": ns.to_string(), "server": "touchplan-view"});
        if let Some(r) = robot {
            m["joint_names"] = json!(r.joint_names.join(","));
        }
        m
    }
}

/// The schema of `/joint_states`.
fn joint_states_schema() -> Value {
    let numbers = |d: &str| json!({"type": "array", "items": {"type": "number"}, "description": d});
    json!({
        "title": JOINT_STATES_SCHEMA,
        "description": "A joint state with the URDF's joint names (ethercat/joint_state)",
        "type": "object",
        "properties": {
            "timestamp": {
                "type": "object",
                "description": "Wall clock of the sample",
                "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}
            },
            "cycle": {"type": "integer", "description": "The cycle k"},
            "name": {"type": "array", "items": {"type": "string"}, "description": "Joint names"},
            "position": numbers("Joint positions (m or rad)"),
            "velocity": numbers("Joint velocities (m/s or rad/s)")
        }
    })
}

/// A `/joint_states` message: `js` with `names`, stamped `wall_ns`; `None` when the count does
/// not fit the names.
pub fn joint_states(js: &JointState, names: &[String], wall_ns: u64) -> Option<Value> {
    let n = js.count as usize;
    if n != names.len() || n > js.position.len() {
        return None;
    }
    Some(json!({
        "timestamp": {"sec": wall_ns / 1_000_000_000, "nsec": wall_ns % 1_000_000_000},
        "cycle": js.header.cycle,
        "name": names,
        "position": &js.position[..n],
        "velocity": &js.velocity[..n],
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot() -> Robot {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/robot/crops9.urdf"
        );
        Robot::from_urdf_file(std::path::Path::new(path)).expect("the shipped URDF")
    }

    #[test]
    fn every_registry_topic_and_the_robot_channels_are_advertised_once() {
        let r = robot();
        let t = ChannelTable::new(Some(&r));
        assert_eq!(t.len(), TOPICS.len() + 4);
        for (i, c) in t.channels.iter().enumerate() {
            assert_eq!(c.id as usize, i + 1, "ids are positions");
            let _: Value = serde_json::from_str(&c.schema).expect("schema is JSON");
        }
        for topic in TOPICS.iter() {
            let c = &t.channels[topic_channel(topic) as usize - 1];
            assert_eq!(
                (c.topic.as_str(), c.schema_name.as_str()),
                (topic.suffix, topic.type_name)
            );
        }
        let tf = &t.channels[t.tf.expect("tf") as usize - 1];
        assert_eq!(tf.schema_name, "foxglove.FrameTransforms");
        let bare = ChannelTable::new(None);
        assert_eq!((bare.len(), bare.tf), (TOPICS.len(), None));
    }

    #[test]
    fn named_joint_states_fit_the_model_or_are_none() {
        let r = robot();
        let mut js = JointState {
            count: r.joint_names.len() as u32,
            ..Default::default()
        };
        js.position[1] = 0.25;
        js.velocity[1] = -0.5;
        let v = joint_states(&js, &r.joint_names, 1_500_000_000).expect("fits");
        assert_eq!(v["name"][1], r.joint_names[1].as_str());
        assert_eq!(
            (v["position"][1].as_f64(), v["velocity"][1].as_f64()),
            (Some(0.25), Some(-0.5))
        );
        assert_eq!(v["timestamp"]["nsec"], 500_000_000);
        js.count -= 1;
        assert!(joint_states(&js, &r.joint_names, 0).is_none());
    }
}
