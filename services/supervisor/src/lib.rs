//! # touchplan-supervisor: launch, watch, power
//!
//! The supervisor behind the `touchplan` command (ros2_control's manager, Erlang's supervisor):
//! it reads a launch file ([`launch`]), starts the stages in order ([`spawn`]: each in its own
//! process group, with a parent-death signal so that no stage outlives it), waits for each to
//! report Ready in its heartbeat, then energizes the power relay through the dead-man refresh
//! ([`power`]: sim or GPIO). It watches exits (SIGCHLD), heartbeats and reported states
//! ([`watch`]), restarts stages by their policy ([`policy`]), cuts power when a critical stage
//! fails or a stage is given up, answers `touchplan status | stop | restart` over iceoryx2
//! request-response ([`touchplan_ipc::control`]; the client side of those commands is
//! [`client`]) and tells systemd how it is ([`notify`]). [`goal`] is the client side of task
//! goals (`touchplan goal`, `touchplan up --demo`); [`iox2_config`] writes the iceoryx2
//! configuration file for iceoryx2's own tools.

pub mod bridge;
pub mod client;
pub mod deadman;
pub mod goal;
pub mod iox2_config;
pub mod launch;
pub mod lifecycle;
pub mod notify;
pub mod phase;
pub mod policy;
pub mod power;
pub mod spawn;
pub mod tail;
pub mod up;
pub mod watch;
