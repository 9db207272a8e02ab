//! # touchplan-record: every service of a namespace to an MCAP file
//!
//! A pure observer: one iceoryx2 node of its own, subscribers only (it opens existing services
//! and never creates one; services that appear later are picked up within 100 ms), the largest
//! buffer each service allows, and safe overflow, so a slow recorder only loses its own samples
//! and never blocks a stage. Losses are counted per channel from the publishers' `header.seq`.
//! Receiving and writing run in two threads of their own joined by a bounded queue: disk I/O
//! never stalls the receiving.
//!
//! The file: one MCAP channel per topic of [`touchplan_ipc::topics`] (see [`Channel`]), schema
//! encoding `jsonschema`, message encoding `json` (one object per sample, field names as in
//! `ipc/src/types.rs`, see [`json`]), `log_time` = the sample's `header.t_produced_ns` (else the
//! receive time), `publish_time` = the receive time (both CLOCK_MONOTONIC ns), zstd chunks and a
//! summary section (Foxglove Studio and PlotJuggler open it).
//!
//! ```no_run
//! use touchplan_record::{Channel, Recorder};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let ns = touchplan_ipc::Namespace::new("touchplan")?;
//! let rec = Recorder::builder(ns).output("run.mcap").start()?;
//! // ... the pipeline runs ...
//! let summary = rec.stop()?;
//! assert!(summary.channel(Channel::JointState).is_some());
//! println!("{summary}");
//! # Ok(()) }
//! ```

pub mod channel;
pub mod json;
mod recorder;
mod summary;

pub use channel::Channel;
pub use recorder::{RecordError, Recorder, RecorderBuilder, RecorderHandle};
pub use summary::{ChannelStats, Summary};
