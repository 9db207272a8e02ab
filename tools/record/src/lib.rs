//! # touchplan-record: every service of a namespace to an MCAP file
//!
//! A pure observer: one iceoryx2 node of its own, subscribers only (it opens existing services
//! and never creates one; services that appear later are picked up within 100 ms), the largest
//! buffer each service allows, and safe overflow, so a slow recorder only loses its own samples
//! and never blocks a stage. Losses are counted per topic from the publishers' `header.seq`.
//! Receiving ([`receive`]) and writing ([`file`]) run in two threads of their own joined by a
//! bounded queue: disk I/O never stalls the receiving.
//!
//! The file: one MCAP channel per topic of the registry ([`touchplan_ipc::registry::TOPICS`]),
//! its topic the service name below the namespace (`ethercat/joint_state`), its schema named by
//! the iceoryx2 type name (`touchplan.JointState.v1`, encoding `jsonschema`, with every field's
//! documentation and unit), message encoding `json` ([`touchplan_ipc::json`]: flags and codes
//! as names, no padding, arrays trimmed to their count); `log_time` the wall clock of the
//! sample's `header.t_produced_ns` (the payload keeps the CLOCK_MONOTONIC stamps, metadata
//! `clock_offset_ns` converts), `publish_time` the receive time. With a robot model (the URDF,
//! default `config/robot/crops9.urdf`) the joint names are in the metadata and the joint state
//! channel, `/tf` carries the URDF joints' transforms as `foxglove.FrameTransforms` ([`tf`]) and
//! `/robot_description` the URDF (one message, at the first sample), so the arm replays in 3D
//! (with the layout of the live view, `config/foxglove/touchplan.json`). The URDF, the launch file and the configurations it names are attachments;
//! the `touchplan` metadata record holds the commit, the namespace, joint and link names
//! ([`context`]). zstd chunks and a summary section (Foxglove and PlotJuggler open it).
//!
//! ```no_run
//! use touchplan_ipc::topics;
//! use touchplan_record::Recorder;
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let ns = touchplan_ipc::Namespace::new("touchplan")?;
//! let rec = Recorder::builder(ns).output("run.mcap").start()?;
//! // ... the pipeline runs ...
//! let summary = rec.stop()?;
//! let js = touchplan_ipc::registry::info(&topics::JOINT_STATE).expect("registered");
//! assert!(summary.channel(js).is_some());
//! println!("{summary}");
//! # Ok(()) }
//! ```

pub mod context;
pub mod file;
pub mod receive;
mod recorder;
mod summary;
pub mod tf;

pub use recorder::{RecordError, Recorder, RecorderBuilder, RecorderHandle};
pub use summary::{ChannelStats, Summary};
