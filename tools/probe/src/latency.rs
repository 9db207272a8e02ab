//! Latency of live traffic: a pure observer of a running namespace.
//!
//! The observer has its own iceoryx2 node with subscribers only (never a publisher, never a
//! listener or notifier, so no stage does any extra work for it beyond delivering one more
//! sample to a subscriber queue). It reads the [`Header`](touchplan_ipc::Header) of every
//! sample and matches samples of the same 1 kHz cycle k:
//!
//! ```text
//! tick k ──> process_data_out k ──> process_data_in k ──> joint_state k ──> contact_force k
//!   (ethercat)                (sim)                 (ethercat)         (filter)
//!        ──> joint_command k ──> applied: the exchange k' (normally k+1) whose joint state says
//!             (planner)          cmd_cycle = k and cmd_t_produced_ns = the command's t_produced
//! ```
//!
//! Each arrow is a *hop* (the difference of the two samples' `t_produced_ns`; the first one
//! starts at the cycle's `t_cycle_ns`). *End-to-end* latencies start at the tick of cycle k; the
//! headline is [`HEADLINE`], tick k to joint command k published, which must stay below one
//! period for the command to be applied at tick k+1. All stamps are CLOCK_MONOTONIC, comparable
//! across the processes of one machine.
//!
//! Matching needs no allocation per sample: [`Matcher`] keeps a fixed ring of [`RING`] cycle
//! slots; a cycle is *finalized* (its hops recorded into fixed-size [`Histogram`]s) once the
//! newest cycle seen is [`LAG`] cycles further, so samples may arrive in any order within
//! 100 ms. Samples for an already finalized cycle are counted as `late`.
//!
//! One concept a file: [`matcher`] (the cycle matching and counters), [`report`] (what is
//! reported), [`table`] (printing it), [`observe`] (the observer's loop over every registry
//! topic), [`procfs`] (RSS from `/proc`).

pub mod matcher;
pub mod observe;
pub mod procfs;
pub mod report;
pub mod table;

pub use matcher::{CommandCounts, Matcher, StageEntry, TopicCounter};
pub use observe::{ObserveOptions, observe};
pub use procfs::read_rss;
pub use report::{DeadlineMisses, LatencyReport, LatencyStats, StageStats, TopicStats};
pub use table::print_table;

/// Cycle slots held for matching (a power of two).
pub const RING: usize = 512;
/// A cycle is finalized when the newest cycle seen is this many cycles further.
pub const LAG: u64 = 100;
/// Stages whose heartbeats are tracked at most.
pub const MAX_STAGES: usize = 16;

/// The hops, in pipeline order (keys of the JSON output).
pub const HOPS: [(&str, &str); 6] = [
    ("cycle_start->process_data_out", "ethercat"),
    ("process_data_out->process_data_in", "sim"),
    ("process_data_in->joint_state", "ethercat"),
    ("joint_state->contact_force", "filter"),
    ("joint_state->joint_command", "planner"),
    ("joint_command->applied", "ethercat"),
];
/// The end-to-end latencies, all from the tick of cycle k (keys of the JSON output).
pub const END_TO_END: [&str; 4] = [
    "cycle_start->joint_state",
    "cycle_start->contact_force",
    "cycle_start->joint_command",
    "cycle_start->applied",
];
/// The headline latency.
pub const HEADLINE: &str = "cycle_start->joint_command";
const HEADLINE_INDEX: usize = 2;
