//! # touchplan-runtime: the stage runtime every touchplan process uses
//!
//! One job: run a process of touchplan on the contracts of `touchplan-ipc`, the same way in
//! every stage and tool:
//!
//! - [`Stage`]: the helper every process uses (node, heartbeat, standby and promotion,
//!   zero-allocation wait, clean end on SIGTERM/SIGINT); [`create_node`] for tools;
//! - [`cycle`]: [`cycle::CycleStep`], the seam between a stage's logic (in its library, no
//!   iceoryx2, no clock) and its ports;
//! - [`PeriodicTimer`]: the absolute-time 1 kHz clock; [`Waiter`]: one wait on listeners,
//!   timers and signals; [`lockstep`]: the lockstep clock's ports (the cycle master, a
//!   participant's acknowledgement, a follower of the master's phases);
//! - [`cli`]: the common command-line flags and logging; [`exit`]: exit codes (78 for a
//!   configuration error); [`rt`]: real-time settings; [`signals`]: signal handling;
//! - [`alloc`]: the stage allocator (counting, for the no-allocation tests);
//!   [`episodes`]: rate-limited logs of repeated events; [`shm`]: `/dev/shm` checks;
//! - [`testing`]: sandboxes for tests that launch processes.
//!
//! The contracts themselves (sample types, the topic registry, services, QoS) are
//! `touchplan-ipc`; this crate adds the runtime around them (clap, tracing-subscriber, signal
//! and timer file descriptors).

pub mod alloc;
pub mod cli;
pub mod clock;
pub mod cycle;
pub mod episodes;
pub mod exit;
pub mod lockstep;
pub mod rt;
pub mod shm;
pub mod signals;
pub mod stage;
pub mod testing;
pub mod waiter;

pub use clock::{ClockError, PeriodicTimer, Tick};
pub use stage::{
    CycleStart, STANDBY_ENV, STANDBY_SUFFIX, Stage, StageBuilder, StageError, Transition,
    create_node,
};
/// The life-cycle states a [`Stage`] reports (a contract type of `touchplan-ipc`).
pub use touchplan_ipc::StageState;
pub use waiter::{Ready, Token, WaitError, Waiter, Wake};
