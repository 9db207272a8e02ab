//! Goals from the network, read and checked the way local goals are before they reach
//! `planner/goal`:
//!
//! - JSON (`touchplan/<namespace>/planner/goal`): exactly the path of `touchplan topic pub
//!   task_goal`: the registry's strict JSON form of `TaskGoal` (unknown fields, wrong types,
//!   wrong lengths refused with the path of the value; JSON has no NaN);
//! - ROS 2 `geometry_msgs/msg/PointStamped`: one way-point at `point`, in the configured
//!   frame only, finite only; its `goal_id` is the header stamp in ns (so the sender knows the
//!   key of its acknowledgement), or a bridge counter for a zero stamp.
//!
//! The planner then validates every goal against the robot (reach, workspace, collision,
//! speed) and answers; the bridge relays that answer ([`crate::acks`]).

use crate::ros2::msgs::PointStamped;
use touchplan_ipc::registry;
use touchplan_ipc::{TaskGoal, topics};

/// The largest goal payload taken (bytes).
pub const MAX_PAYLOAD: usize = 64 * 1024;

/// A refused write: the goal id it named (0: none found) and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refusal {
    /// The goal id, where one could be read.
    pub goal_id: u64,
    /// Why.
    pub reason: String,
}

fn refuse(goal_id: u64, reason: impl Into<String>) -> Refusal {
    Refusal {
        goal_id,
        reason: reason.into(),
    }
}

/// A `TaskGoal` from its JSON form.
pub fn goal_from_json(payload: &[u8]) -> Result<TaskGoal, Refusal> {
    if payload.len() > MAX_PAYLOAD {
        return Err(refuse(
            0,
            format!("{} bytes: larger than {MAX_PAYLOAD}", payload.len()),
        ));
    }
    let v: serde_json::Value =
        serde_json::from_slice(payload).map_err(|e| refuse(0, format!("not JSON: {e}")))?;
    let id = v
        .get("goal_id")
        .and_then(serde_json::Value::as_u64)
        .unwrap_or(0);
    let topic = registry::info(&topics::TASK_GOAL)
        .ok_or_else(|| refuse(id, "task_goal is not in the registry"))?;
    let sample = topic
        .sample_from_json(&v)
        .map_err(|e| refuse(id, format!("bad {}: {e}", topic.type_name)))?;
    sample
        .get::<TaskGoal>()
        .ok_or_else(|| refuse(id, "not a TaskGoal"))
}

/// A one-way-point `TaskGoal` from a ROS 2 point; `counter` gives an id for a zero stamp.
pub fn goal_from_point(
    payload: &[u8],
    frame_id: &str,
    max_speed: f64,
    counter: impl FnOnce() -> u64,
) -> Result<TaskGoal, Refusal> {
    if payload.len() > MAX_PAYLOAD {
        return Err(refuse(
            0,
            format!("{} bytes: larger than {MAX_PAYLOAD}", payload.len()),
        ));
    }
    let p = PointStamped::from_cdr(payload)
        .map_err(|e| refuse(0, format!("not a geometry_msgs/msg/PointStamped: {e}")))?;
    let stamp = p.stamp.as_ns();
    let id = if stamp > 0 { stamp as u64 } else { counter() };
    if p.frame_id != frame_id {
        return Err(refuse(
            id,
            format!(
                "frame_id {:?}: goals are taken in {frame_id:?} only",
                p.frame_id
            ),
        ));
    }
    if p.point.iter().any(|v| !v.is_finite()) {
        return Err(refuse(id, format!("point {:?} is not finite", p.point)));
    }
    let mut g = TaskGoal {
        goal_id: id,
        count: 1,
        max_speed,
        ..Default::default()
    };
    g.waypoints[0] = p.point;
    Ok(g)
}

/// The goal id a refused JSON write named, for its acknowledgement.
pub fn json_goal_id(payload: &[u8]) -> u64 {
    serde_json::from_slice::<serde_json::Value>(payload)
        .ok()
        .and_then(|v| v.get("goal_id").and_then(serde_json::Value::as_u64))
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros2::cdr::CdrWriter;

    fn point(sec: i32, frame: &str, p: [f64; 3]) -> Vec<u8> {
        let mut out = Vec::new();
        let mut w = CdrWriter::new(&mut out);
        w.i32(sec);
        w.u32(5);
        w.string(frame);
        for v in p {
            w.f64(v);
        }
        out
    }

    #[test]
    fn a_json_goal_is_read_strictly() {
        let g = goal_from_json(
            br#"{"goal_id": 9, "count": 1, "max_speed": 0.05, "waypoints": [[0.5, 0.0, 1.0]]}"#,
        )
        .expect("valid");
        assert_eq!((g.goal_id, g.count), (9, 1));
        assert_eq!(g.waypoints[0], [0.5, 0.0, 1.0]);
        for (bad, id, why) in [
            (&b"{"[..], 0, "not JSON"),
            (br#"{"goal_id": 4, "speed": 1}"#, 4, "speed"),
            (br#"{"goal_id": 5, "count": "one"}"#, 5, "count"),
            (
                br#"{"goal_id": 6, "count": 2, "waypoints": [[0,0,0]]}"#,
                6,
                "waypoints",
            ),
        ] {
            let e = goal_from_json(bad).expect_err("refused");
            assert_eq!(e.goal_id, id, "{e:?}");
            assert!(e.reason.contains(why), "{e:?}");
        }
        let big = vec![b' '; MAX_PAYLOAD + 1];
        assert!(goal_from_json(&big).is_err());
    }

    #[test]
    fn a_ros2_point_becomes_one_way_point() {
        let g = goal_from_point(
            &point(3, "base_link", [0.1, 0.2, 0.3]),
            "base_link",
            0.05,
            || 1,
        )
        .expect("valid");
        assert_eq!(g.goal_id, 3_000_000_005);
        assert_eq!(g.count, 1);
        assert_eq!(g.max_speed, 0.05);
        assert_eq!(g.waypoints[0], [0.1, 0.2, 0.3]);
        let g = goal_from_point(
            &point(0, "base_link", [0.1, 0.2, 0.3]),
            "base_link",
            0.0,
            || 77,
        )
        .expect("valid");
        assert_eq!(g.goal_id, 5); // nanosec only: still a stamp
        let mut zero = point(0, "base_link", [0.1, 0.2, 0.3]);
        zero[8..12].copy_from_slice(&0u32.to_le_bytes());
        let g = goal_from_point(&zero, "base_link", 0.0, || 77).expect("valid");
        assert_eq!(g.goal_id, 77);
    }

    #[test]
    fn a_bad_ros2_point_is_refused() {
        let e =
            goal_from_point(&point(1, "map", [0.0; 3]), "base_link", 0.0, || 1).expect_err("frame");
        assert!(e.reason.contains("map"), "{e:?}");
        let e = goal_from_point(
            &point(1, "base_link", [f64::NAN, 0.0, 0.0]),
            "base_link",
            0.0,
            || 1,
        )
        .expect_err("NaN");
        assert!(e.reason.contains("not finite"), "{e:?}");
        let e = goal_from_point(&[0, 1, 0, 0, 1], "base_link", 0.0, || 1).expect_err("short");
        assert!(e.reason.contains("PointStamped"), "{e:?}");
    }
}
