//! # touchplan-ipc: the contracts between touchplan's processes
//!
//! Everything two touchplan processes agree on lives here, and nothing else:
//!
//! - [`types`]: every sample type (`#[repr(C)]`, fixed size, iceoryx2 `ZeroCopySend`, explicit
//!   versioned type names, fixed-capacity joint arrays with a count); their layout is written
//!   down in `ipc/LAYOUT.md` ([`layout`]) for C, C++ and Python clients;
//! - [`registry`]: every service (name, sample type, QoS, producer), typed ([`topics`]) and
//!   type-erased for tools ([`registry::TOPICS`]); [`json`]: the JSON form of the sample types
//!   (tools only), with [`names`] for flags and codes;
//! - [`services`]: service names under a namespace, opening services with their QoS, ports;
//! - [`iox`]: touchplan's private iceoryx2 configuration (own root, owner-only, own prefix);
//! - [`cycle`]: [`cycle::CycleStep`], the seam between a stage's logic (in its library, no
//!   iceoryx2, no clock) and its ports;
//! - [`Stage`]: the helper every process uses (node, heartbeat, zero-allocation wait, clean end
//!   on SIGTERM/SIGINT);
//! - [`PeriodicTimer`]: the absolute-time 1 kHz clock;
//! - [`cli`]: the common command-line flags and logging; [`rt`]: real-time settings;
//! - [`alloc`]: the stage allocator; [`testing`]: sandboxes for tests that launch processes.
//!
//! This crate depends on nothing of the project. iceoryx2 is pinned to exactly 0.10.0 (its
//! resource names embed its version: every side must use the same).

pub mod alloc;
pub mod cli;
pub mod clock;
mod contract;
pub mod control;
pub mod cycle;
pub mod episodes;
pub mod exit;
pub mod iox;
pub mod json;
pub mod layout;
pub mod names;
pub mod python;
pub mod registry;
pub mod rt;
pub mod services;
pub mod shm;
pub mod signals;
pub mod stage;
pub mod testing;
pub mod time;
pub mod trust;
pub mod types;
pub mod waiter;

pub use clock::{ClockError, PeriodicTimer, Tick};
pub use contract::{Contract, FieldLayout, JsonKind};
pub use iox::IoxSettings;
pub use registry::{DynPublisher, DynSubscriber, RawSample, TopicInfo, topics};
pub use services::{
    EventTopic, HasHeader, IoxNode, Namespace, Origin, PortError, Producer, PubSubQos, Publisher,
    Service, ServiceError, Subscriber, Topic, drain, notify,
};
pub use stage::{
    CycleStart, STANDBY_ENV, STANDBY_SUFFIX, Stage, StageBuilder, StageError, StageState,
    Transition, create_node,
};
pub use time::monotonic_ns;
pub use types::*;
pub use waiter::{Ready, Token, WaitError, Waiter, Wake};

/// Re-export of the pinned iceoryx2, so that stages use exactly the contract's version.
pub use iceoryx2;
