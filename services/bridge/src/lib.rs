//! # touchplan-bridge: selected services on Zenoh, goals back in
//!
//! One job: make chosen touchplan topics readable beyond the host, by plain Zenoh clients
//! (JSON) and by ROS 2 nodes on rmw_zenoh (CDR), and be the only way remote writes (task goals)
//! come in, without ever making a stage wait.
//!
//! ```text
//!  iceoryx2 (shared memory)            stage thread                  network thread + Zenoh runtime
//!  joint_state, contact_force, ... --> drain every poll_us --offer--> encode (JSON | CDR), put
//!                                      trust, rate limit      (bounded, drop + count when full)
//!  planner/goal  <-- publish --------- relay, follow acks <--goals--- subscriber callbacks: check
//!  planner/status -------------------> acks ---------------offer---->  put .../goal_ack/<id>
//! ```
//!
//! - [`config`]: what goes out (per topic: JSON, a ROS 2 topic, a rate limit, a queue), whether
//!   goals come in; [`session`]: the Zenoh configuration (localhost by default, ACL and TLS from
//!   a Zenoh file);
//! - [`stage`]: the stage thread (the only iceoryx2 user); [`outbound`]: the bounded hand-over;
//!   [`network`]: the Zenoh side; [`rate`]: rate limits by sample stamps;
//! - [`inbound`]: goals checked like local ones; [`acks`]: the planner's answers relayed back;
//! - [`ros2`]: CDR, the ROS 2 messages, REP 2011 type hashes, rmw_zenoh's keys and tokens;
//! - [`counters`]: published, dropped and refused, into `bridge/status`;
//! - [`run`]: the process from its configuration to its end (the binary calls it).

pub mod acks;
pub mod config;
pub mod counters;
pub mod inbound;
pub mod network;
pub mod outbound;
pub mod rate;
pub mod ros2;
pub mod run;
pub mod session;
pub mod stage;
