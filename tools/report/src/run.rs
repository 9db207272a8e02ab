//! One recording, loaded: the time series the figures and the table need.

use serde::Deserialize;
use std::path::{Path, PathBuf};
use touchplan_ipc::topics;

/// Errors loading a recording.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a readable MCAP file.
    #[error("{path}: not a readable MCAP file: {reason}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// mcap's error.
        reason: String,
    },
    /// A message could not be decoded.
    #[error("{path}: message {index} on {topic}: {reason}")]
    Message {
        /// The file.
        path: PathBuf,
        /// Index of the message in the file.
        index: usize,
        /// Its topic.
        topic: String,
        /// The JSON error.
        reason: String,
    },
}

/// A time series: `t` in seconds from the run's time zero, `v` the values.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Series {
    /// Times (s), ascending.
    pub t: Vec<f64>,
    /// Values.
    pub v: Vec<f64>,
}

impl Series {
    /// A series from `(t, v)` pairs (sorted by t here).
    pub fn from_pairs(mut pairs: Vec<(f64, f64)>) -> Self {
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (t, v) = pairs.into_iter().unzip();
        Self { t, v }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// No samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Largest finite value (NaN if none).
    pub fn max(&self) -> f64 {
        self.v
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(f64::NAN, f64::max)
    }

    /// The samples with `t >= from`.
    pub fn since(&self, from: f64) -> Series {
        let i = self.t.partition_point(|&t| t < from);
        Series {
            t: self.t[i..].to_vec(),
            v: self.v[i..].to_vec(),
        }
    }
}

/// One sample of the end effector: actual `w` and desired `w_d` (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EePoint {
    /// Time (s).
    pub t: f64,
    /// Actual position w.
    pub w: [f64; 3],
    /// Desired position w_d.
    pub w_d: [f64; 3],
}

/// The task-space goal of the run.
#[derive(Debug, Clone, PartialEq)]
pub struct Goal {
    /// When it was sent (s; 0 by construction when the goal sets time zero).
    pub t: f64,
    /// Its way-points (m).
    pub waypoints: Vec<[f64; 3]>,
    /// Segment durations (s).
    pub durations: Vec<f64>,
}

/// A loaded recording of one controller.
#[derive(Debug, Clone, Default)]
pub struct Run {
    /// The controller's label.
    pub label: String,
    /// The file it came from.
    pub path: PathBuf,
    /// CLOCK_MONOTONIC (ns) of time zero: the first task goal, else the first joint state.
    pub t0_ns: u64,
    /// |F_sen| of the tactile module (N): `tactile/sample` `force`, the module's estimate,
    /// eq. (3); samples flagged STALE (no reading) are left out.
    pub force: Series,
    /// |F_sen| after the filter stage (N): `filter/contact_force` `contacts[0].force_sen`.
    pub contact_force: Series,
    /// q_dot^T q_dot of the measured joint velocities (`ethercat/joint_state` `velocity`).
    pub q_dot_sq: Series,
    /// max_i |q_dot_i| of the measured joint velocities (rad/s, m/s for the lift).
    pub joint_speed: Series,
    /// q_dot^T q_dot of the planner's command (`planner/status` `q_dot_sq`).
    pub command_q_dot_sq: Series,
    /// End-effector positions from `planner/status`.
    pub ee: Vec<EePoint>,
    /// The first goal of the run.
    pub goal: Option<Goal>,
}

impl Run {
    /// What the figures and the table need but this recording lacks: the topic and why, for
    /// the force (Fig. 6, `tactile/sample` samples with a reading) and the joint velocities
    /// (Fig. 7, `ethercat/joint_state`). Empty when both are there.
    pub fn missing(&self) -> Vec<String> {
        let mut m = Vec::new();
        if self.force.is_empty() {
            m.push(format!(
                "no {} sample with a reading (Fig. 6 and the force columns)",
                topics::TACTILE.suffix
            ));
        }
        if self.q_dot_sq.is_empty() {
            m.push(format!(
                "no {} sample (Fig. 7 and the joint speed columns)",
                topics::JOINT_STATE.suffix
            ));
        }
        m
    }
}

#[derive(Deserialize)]
struct Hdr {
    t_produced_ns: u64,
}

#[derive(Deserialize)]
struct TactileMsg {
    header: Hdr,
    /// Flag names (`touchplan_ipc::json`).
    flags: Vec<String>,
    force: [Option<f64>; 3],
}

#[derive(Deserialize)]
struct ContactMsg {
    force_sen: [Option<f64>; 3],
}

#[derive(Deserialize)]
struct ContactForceMsg {
    header: Hdr,
    contacts: Vec<ContactMsg>,
}

#[derive(Deserialize)]
struct JointStateMsg {
    header: Hdr,
    velocity: Vec<Option<f64>>,
}

#[derive(Deserialize)]
struct StatusMsg {
    header: Hdr,
    w: [Option<f64>; 3],
    w_d: [Option<f64>; 3],
    q_dot_sq: Option<f64>,
}

#[derive(Deserialize)]
struct GoalMsg {
    header: Hdr,
    waypoints: Vec<[Option<f64>; 3]>,
    durations: Vec<Option<f64>>,
}

/// The tactile module's STALE flag (no reading: the wrench fields are zero).
const TACTILE_STALE: &str = "stale";

/// CLOCK_REALTIME - CLOCK_MONOTONIC of the recording (its `touchplan` metadata record; 0 for a
/// file without one): converts a message's wall-clock log time back to the samples' clock.
fn clock_offset_ns(bytes: &[u8]) -> i128 {
    let Ok(Some(summary)) = mcap::read::Summary::read(bytes) else {
        return 0;
    };
    summary
        .metadata_indexes
        .iter()
        .filter(|i| i.name == "touchplan")
        .find_map(|i| mcap::read::metadata(bytes, i).ok())
        .and_then(|m| m.metadata.get("clock_offset_ns")?.parse().ok())
        .unwrap_or(0)
}

fn num(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

fn norm(v: [Option<f64>; 3]) -> f64 {
    v.iter().map(|x| num(*x).powi(2)).sum::<f64>().sqrt()
}

fn vec3(v: [Option<f64>; 3]) -> [f64; 3] {
    [num(v[0]), num(v[1]), num(v[2])]
}

/// Loads the series of a recording made by touchplan-record.
pub fn load_run(path: impl AsRef<Path>, label: &str) -> Result<Run, LoadError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| LoadError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let mcap_err = |e: mcap::McapError| LoadError::Mcap {
        path: path.to_path_buf(),
        reason: e.to_string(),
    };
    let mut force = Vec::new();
    let mut contact = Vec::new();
    let mut qsq = Vec::new();
    let mut speed = Vec::new();
    let mut cmd_qsq = Vec::new();
    let mut ee: Vec<(u64, [f64; 3], [f64; 3])> = Vec::new();
    let mut goals: Vec<(u64, GoalMsg)> = Vec::new();
    let mut first_js: Option<u64> = None;
    let offset = clock_offset_ns(&bytes);
    for (index, msg) in mcap::MessageStream::new(&bytes)
        .map_err(mcap_err)?
        .enumerate()
    {
        let msg = msg.map_err(mcap_err)?;
        let topic = msg.channel.topic.as_str();
        let bad = |e: serde_json::Error| LoadError::Message {
            path: path.to_path_buf(),
            index,
            topic: msg.channel.topic.clone(),
            reason: e.to_string(),
        };
        let time = |h: &Hdr| {
            if h.t_produced_ns != 0 {
                h.t_produced_ns
            } else {
                u64::try_from(i128::from(msg.log_time) - offset).unwrap_or(0)
            }
        };
        if topic == topics::TACTILE.suffix {
            let m: TactileMsg = serde_json::from_slice(&msg.data).map_err(bad)?;
            if !m.flags.iter().any(|f| f == TACTILE_STALE) {
                force.push((time(&m.header), norm(m.force)));
            }
        } else if topic == topics::CONTACT_FORCE.suffix {
            let m: ContactForceMsg = serde_json::from_slice(&msg.data).map_err(bad)?;
            if let Some(c) = m.contacts.first() {
                contact.push((time(&m.header), norm(c.force_sen)));
            }
        } else if topic == topics::JOINT_STATE.suffix {
            let m: JointStateMsg = serde_json::from_slice(&msg.data).map_err(bad)?;
            let t = time(&m.header);
            first_js = Some(first_js.map_or(t, |f| f.min(t)));
            let v: Vec<f64> = m.velocity.iter().map(|x| num(*x)).collect();
            qsq.push((t, v.iter().map(|x| x * x).sum::<f64>()));
            speed.push((t, v.iter().map(|x| x.abs()).fold(0.0, f64::max)));
        } else if topic == topics::PLANNER_STATUS.suffix {
            let m: StatusMsg = serde_json::from_slice(&msg.data).map_err(bad)?;
            let t = time(&m.header);
            cmd_qsq.push((t, num(m.q_dot_sq)));
            ee.push((t, vec3(m.w), vec3(m.w_d)));
        } else if topic == topics::TASK_GOAL.suffix {
            let m: GoalMsg = serde_json::from_slice(&msg.data).map_err(bad)?;
            goals.push((time(&m.header), m));
        }
    }
    goals.sort_by_key(|g| g.0);
    let first_goal = goals.into_iter().next();
    let t0_ns = first_goal
        .as_ref()
        .map(|g| g.0)
        .or(first_js)
        .unwrap_or_default();
    let sec = |t: u64| (t as i128 - t0_ns as i128) as f64 * 1e-9;
    let series =
        |v: Vec<(u64, f64)>| Series::from_pairs(v.into_iter().map(|(t, x)| (sec(t), x)).collect());
    let mut ee: Vec<EePoint> = ee
        .into_iter()
        .map(|(t, w, w_d)| EePoint { t: sec(t), w, w_d })
        .collect();
    ee.sort_by(|a, b| a.t.total_cmp(&b.t));
    Ok(Run {
        label: label.to_string(),
        path: path.to_path_buf(),
        t0_ns,
        force: series(force),
        contact_force: series(contact),
        q_dot_sq: series(qsq),
        joint_speed: series(speed),
        command_q_dot_sq: series(cmd_qsq),
        ee,
        goal: first_goal.map(|(t, g)| Goal {
            t: sec(t),
            waypoints: g.waypoints.into_iter().map(vec3).collect(),
            durations: g.durations.into_iter().map(num).collect(),
        }),
    })
}
