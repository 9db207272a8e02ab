//! The ROS 2 messages the bridge speaks, mapped from and to touchplan's samples:
//!
//! | touchplan | ROS 2 | mapping |
//! |---|---|---|
//! | `JointState` (`ethercat/joint_state`) | `sensor_msgs/msg/JointState` | `name` from the robot model, `position`, `velocity` (SI); `effort` empty (the drives report none) |
//! | `ContactForce` (`filter/contact_force`) | `geometry_msgs/msg/WrenchStamped` | `wrench.force` = F_sen of the configured contact (filtered, world frame, N); `wrench.torque` zero (the sample carries none) |
//! | `PlannerStatus` (`planner/status`) | `geometry_msgs/msg/PointStamped` | `point` = the end effector's position w (world frame, m) |
//! | `TaskGoal` (in) | `geometry_msgs/msg/PointStamped` | one way-point at `point` |
//!
//! Every header has `frame_id` from the configuration and `stamp` = the sample's
//! `t_produced_ns` moved from CLOCK_MONOTONIC to the wall clock (ROS 2 stamps are wall time).

use super::cdr::{CdrError, CdrReader, CdrWriter};
use touchplan_ipc::registry::{RawSample, TopicInfo};
use touchplan_ipc::{ContactForce, JointState, MAX_CONTACTS, MAX_JOINTS, PlannerStatus};

/// A ROS 2 message type of the bridge.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RosType {
    /// `sensor_msgs/msg/JointState`.
    JointState,
    /// `geometry_msgs/msg/WrenchStamped`.
    WrenchStamped,
    /// `geometry_msgs/msg/PointStamped`.
    PointStamped,
}

impl RosType {
    /// The type that fits a registry topic's samples, if one does.
    pub fn for_topic(t: &TopicInfo) -> Option<Self> {
        if t.is::<JointState>() {
            Some(Self::JointState)
        } else if t.is::<ContactForce>() {
            Some(Self::WrenchStamped)
        } else if t.is::<PlannerStatus>() {
            Some(Self::PointStamped)
        } else {
            None
        }
    }

    /// The ROS 2 type name (`sensor_msgs/msg/JointState`).
    pub fn name(self) -> &'static str {
        match self {
            Self::JointState => "sensor_msgs/msg/JointState",
            Self::WrenchStamped => "geometry_msgs/msg/WrenchStamped",
            Self::PointStamped => "geometry_msgs/msg/PointStamped",
        }
    }

    /// The DDS type name rmw_zenoh puts in keys (`sensor_msgs::msg::dds_::JointState_`).
    pub fn dds_name(self) -> String {
        let name = self.name();
        let mut parts = name.split('/');
        let (pkg, kind, ty) = (
            parts.next().unwrap_or_default(),
            parts.next().unwrap_or_default(),
            parts.next().unwrap_or_default(),
        );
        format!("{pkg}::{kind}::dds_::{ty}_")
    }
}

/// A ROS 2 `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RosTime {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, `< 1e9`.
    pub nanosec: u32,
}

impl RosTime {
    /// From nanoseconds since the epoch (clamped to what an `int32` of seconds holds).
    pub fn from_ns(ns: i64) -> Self {
        let sec = ns.div_euclid(1_000_000_000);
        let nanosec = ns.rem_euclid(1_000_000_000) as u32;
        Self {
            sec: sec.clamp(i32::MIN as i64, i32::MAX as i64) as i32,
            nanosec,
        }
    }

    /// As nanoseconds since the epoch.
    pub fn as_ns(self) -> i64 {
        self.sec as i64 * 1_000_000_000 + self.nanosec as i64
    }
}

/// What the encoders need besides the sample.
#[derive(Debug, Clone)]
pub struct Encoder {
    /// `header.frame_id`.
    pub frame_id: String,
    /// Joint names in chain order (missing ones are `joint_<i>`).
    pub joint_names: Vec<String>,
    /// CLOCK_REALTIME minus CLOCK_MONOTONIC (ns): monotonic stamps to wall time.
    pub wall_offset_ns: i64,
    fallback_names: Vec<String>,
}

impl Encoder {
    /// An encoder with these names.
    pub fn new(frame_id: &str, joint_names: Vec<String>) -> Self {
        Self {
            frame_id: frame_id.to_string(),
            joint_names,
            wall_offset_ns: wall_offset_ns(),
            fallback_names: (0..MAX_JOINTS).map(|i| format!("joint_{i}")).collect(),
        }
    }

    /// Re-reads the clock offset (call now and then: NTP moves the wall clock).
    pub fn refresh_clock(&mut self) {
        self.wall_offset_ns = wall_offset_ns();
    }

    fn stamp(&self, t_mono_ns: u64) -> RosTime {
        RosTime::from_ns(t_mono_ns as i64 + self.wall_offset_ns)
    }

    fn header(&self, w: &mut CdrWriter<'_>, t_mono_ns: u64) {
        let s = self.stamp(t_mono_ns);
        w.i32(s.sec);
        w.u32(s.nanosec);
        w.string(&self.frame_id);
    }

    /// Writes `sample` as `ty` into `out` (cleared first); `contact` picks the contact of a
    /// `ContactForce`. `false`: the sample is not of the type's topic.
    pub fn encode(
        &self,
        ty: RosType,
        sample: &RawSample,
        contact: usize,
        out: &mut Vec<u8>,
    ) -> bool {
        let mut w = CdrWriter::new(out);
        match ty {
            RosType::JointState => {
                let Some(js) = sample.get::<JointState>() else {
                    return false;
                };
                let n = (js.count as usize).min(MAX_JOINTS);
                self.header(&mut w, js.header.t_produced_ns);
                w.u32(n as u32);
                for i in 0..n {
                    let name = self.joint_names.get(i).unwrap_or(&self.fallback_names[i]);
                    w.string(name);
                }
                w.f64_seq(&js.position[..n]);
                w.f64_seq(&js.velocity[..n]);
                w.f64_seq(&[]);
            }
            RosType::WrenchStamped => {
                let Some(cf) = sample.get::<ContactForce>() else {
                    return false;
                };
                self.header(&mut w, cf.header.t_produced_ns);
                let f = if contact < (cf.count as usize).min(MAX_CONTACTS) {
                    cf.contacts[contact].force_sen
                } else {
                    [0.0; 3]
                };
                for v in f {
                    w.f64(v);
                }
                for _ in 0..3 {
                    w.f64(0.0);
                }
            }
            RosType::PointStamped => {
                let Some(ps) = sample.get::<PlannerStatus>() else {
                    return false;
                };
                self.header(&mut w, ps.header.t_produced_ns);
                for v in ps.w {
                    w.f64(v);
                }
            }
        }
        true
    }
}

/// CLOCK_REALTIME minus CLOCK_MONOTONIC, now (ns).
pub fn wall_offset_ns() -> i64 {
    let now = |clock| {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `ts` is a valid timespec to write to.
        unsafe { libc::clock_gettime(clock, &mut ts) };
        ts.tv_sec * 1_000_000_000 + ts.tv_nsec
    };
    now(libc::CLOCK_REALTIME) - now(libc::CLOCK_MONOTONIC)
}

/// A `geometry_msgs/msg/PointStamped` read from CDR.
#[derive(Debug, Clone, PartialEq)]
pub struct PointStamped {
    /// `header.stamp`.
    pub stamp: RosTime,
    /// `header.frame_id`.
    pub frame_id: String,
    /// `point`.
    pub point: [f64; 3],
}

impl PointStamped {
    /// Reads one (either byte order; trailing bytes are ignored, as by ROS 2 readers).
    pub fn from_cdr(data: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(data)?;
        let sec = r.i32("header.stamp.sec")?;
        let nanosec = r.u32("header.stamp.nanosec")?;
        let frame_id = r.string("header.frame_id")?.to_string();
        let point = [r.f64("point.x")?, r.f64("point.y")?, r.f64("point.z")?];
        Ok(Self {
            stamp: RosTime { sec, nanosec },
            frame_id,
            point,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use touchplan_ipc::registry;
    use touchplan_ipc::topics;

    fn js_sample() -> RawSample {
        let mut js = JointState {
            count: 2,
            ..Default::default()
        };
        js.header.t_produced_ns = 5_000_000_123;
        js.position[..2].copy_from_slice(&[0.25, -1.0]);
        js.velocity[..2].copy_from_slice(&[0.5, 2.0]);
        let t = registry::info(&topics::JOINT_STATE).expect("registry");
        RawSample::new(t, &js).expect("type")
    }

    #[test]
    fn a_joint_state_is_laid_out_as_ros2_does() {
        let mut e = Encoder::new("base_link", vec!["lift".into()]);
        e.wall_offset_ns = 1_000_000_000_000;
        let mut out = Vec::new();
        assert!(e.encode(RosType::JointState, &js_sample(), 0, &mut out));
        let mut want = vec![0u8, 1, 0, 0];
        want.extend_from_slice(&1005i32.to_le_bytes()); // 1e12 + 5e9 ns -> 1005 s
        want.extend_from_slice(&123u32.to_le_bytes());
        want.extend_from_slice(&10u32.to_le_bytes());
        want.extend_from_slice(b"base_link\0"); // ends at 22
        want.extend_from_slice(&[0, 0]); // align 24
        want.extend_from_slice(&2u32.to_le_bytes());
        want.extend_from_slice(&5u32.to_le_bytes());
        want.extend_from_slice(b"lift\0"); // ends at 37
        want.extend_from_slice(&[0, 0, 0]); // align 40
        want.extend_from_slice(&8u32.to_le_bytes());
        want.extend_from_slice(b"joint_1\0"); // the fallback name; ends at 52
        want.extend_from_slice(&2u32.to_le_bytes()); // position count, ends at 56
        want.extend_from_slice(&0.25f64.to_le_bytes());
        want.extend_from_slice(&(-1.0f64).to_le_bytes());
        want.extend_from_slice(&2u32.to_le_bytes()); // velocity count, ends at 76
        want.extend_from_slice(&[0; 4]); // align 80
        want.extend_from_slice(&0.5f64.to_le_bytes());
        want.extend_from_slice(&2.0f64.to_le_bytes());
        want.extend_from_slice(&0u32.to_le_bytes()); // effort: empty
        assert_eq!(out, want);
    }

    /// geometry_msgs/msg/WrenchStamped laid out by hand from the CDR rules: header (stamp
    /// int32 + uint32, frame_id string), then six float64 aligned to 8 from the end of the
    /// encapsulation header.
    #[test]
    fn a_wrench_is_laid_out_as_ros2_does() {
        let mut cf = ContactForce {
            count: 2,
            ..Default::default()
        };
        cf.header.t_produced_ns = 2_500_000_000;
        cf.contacts[1].force_sen = [1.5, -2.0, 0.25];
        let t = registry::info(&topics::CONTACT_FORCE).expect("registry");
        let s = RawSample::new(t, &cf).expect("type");
        let mut e = Encoder::new("base_link", vec![]);
        e.wall_offset_ns = 0;
        let mut out = Vec::new();
        assert!(e.encode(RosType::WrenchStamped, &s, 1, &mut out));
        let mut want = vec![0u8, 1, 0, 0];
        want.extend_from_slice(&2i32.to_le_bytes()); // 2.5 s
        want.extend_from_slice(&500_000_000u32.to_le_bytes());
        want.extend_from_slice(&10u32.to_le_bytes());
        want.extend_from_slice(b"base_link\0"); // ends at 22
        want.extend_from_slice(&[0, 0]); // align 24
        for v in [1.5f64, -2.0, 0.25, 0.0, 0.0, 0.0] {
            want.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(out, want);
        assert_eq!(out.len(), 4 + 24 + 48);
        // A contact the sample does not have: a zero wrench, not a stale one.
        assert!(e.encode(RosType::WrenchStamped, &s, 5, &mut out));
        assert!(out[28..].iter().all(|b| *b == 0));
    }

    #[test]
    fn a_sample_of_another_topic_is_not_encoded() {
        let e = Encoder::new("base_link", vec![]);
        let mut out = Vec::new();
        assert!(!e.encode(RosType::PointStamped, &js_sample(), 0, &mut out));
    }

    #[test]
    fn a_point_goes_out_and_comes_back() {
        let mut ps = PlannerStatus {
            w: [0.5, -0.25, 1.0],
            ..Default::default()
        };
        ps.header.t_produced_ns = 42;
        let t = registry::info(&topics::PLANNER_STATUS).expect("registry");
        let s = RawSample::new(t, &ps).expect("type");
        let mut e = Encoder::new("world", vec![]);
        e.wall_offset_ns = 7_000_000_000;
        let mut out = Vec::new();
        assert!(e.encode(RosType::PointStamped, &s, 0, &mut out));
        let back = PointStamped::from_cdr(&out).expect("decodes");
        assert_eq!(back.point, ps.w);
        assert_eq!(back.frame_id, "world");
        assert_eq!(back.stamp.as_ns(), 7_000_000_042);
    }

    #[test]
    fn names_and_times() {
        assert_eq!(
            RosType::JointState.dds_name(),
            "sensor_msgs::msg::dds_::JointState_"
        );
        assert_eq!(
            RosType::WrenchStamped.dds_name(),
            "geometry_msgs::msg::dds_::WrenchStamped_"
        );
        let t = RosTime::from_ns(-1);
        assert_eq!((t.sec, t.nanosec), (-1, 999_999_999));
        assert_eq!(t.as_ns(), -1);
        assert!(wall_offset_ns() > 0);
    }
}
