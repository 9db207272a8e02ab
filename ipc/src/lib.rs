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
//!   [`control`]: the supervisor's request-response service; [`trust`]: samples trusted from
//!   the producer stage's instance only;
//! - [`StageState`]: the life-cycle states a heartbeat reports;
//! - [`iox`]: touchplan's private iceoryx2 configuration (own root, owner-only, own prefix);
//! - [`monotonic_ns`]: the time base of every header.
//!
//! The stage runtime (the `Stage` helper, the clock, the waiter, command-line flags and
//! logging, real-time settings, test sandboxes) is the crate `touchplan-runtime`: a pure
//! library or a client of the contract needs only this crate, with iceoryx2 and serde.
//!
//! This crate depends on nothing of the project. iceoryx2 is pinned to exactly 0.10.0 (its
//! resource names embed its version: every side must use the same).

mod contract;
pub mod control;
pub mod iox;
pub mod json;
pub mod layout;
pub mod names;
pub mod python;
pub mod registry;
pub mod services;
pub mod state;
pub mod time;
pub mod trust;
pub mod types;

pub use contract::{Contract, FieldLayout, JsonKind};
pub use iox::IoxSettings;
pub use registry::{DynPublisher, DynSubscriber, RawSample, TopicInfo, topics};
pub use services::{
    EventTopic, HasHeader, IoxNode, Namespace, Origin, PortError, Producer, PubSubQos, Publisher,
    Service, ServiceError, Subscriber, Topic, drain, notify,
};
pub use state::StageState;
pub use time::monotonic_ns;
pub use types::*;

/// Re-export of the pinned iceoryx2, so that stages use exactly the contract's version.
pub use iceoryx2;
