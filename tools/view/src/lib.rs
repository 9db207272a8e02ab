//! # touchplan-view: the live view, a namespace served to Foxglove
//!
//! A pure observer like the recorder: one iceoryx2 node of its own, subscribers only (it opens
//! existing services and never creates one), iceoryx2's safe overflow, so a stage never waits
//! for it ([`tap`]). It serves Foxglove's WebSocket protocol v1 (subprotocol
//! `foxglove.websocket.v1`, [`protocol`]) on its own threads: one receives and encodes, one
//! accepts, one per connection writes; between them bounded queues ([`hub`]) that drop and
//! count instead of waiting. Nothing of it runs on a real-time thread.
//!
//! What a Foxglove client sees ([`channels`]): every registry topic as a JSON channel (topic =
//! the service name below the namespace, as in a recording; schema = the registry's JSON
//! schema named by the iceoryx2 type name; flags and codes by name), thinned to at most
//! `rate` messages per second per publisher; with a robot model, `/tf`
//! (`foxglove.FrameTransforms`, one transform per URDF joint from forward kinematics),
//! `/joint_states` (with the joint names) and `/robot_description` (the URDF, also the
//! `/robot_description` parameter) so the 3D panel shows the moving arm, and `/scene`
//! (`foxglove.SceneUpdate`: the contact force as an arrow at the contact point, the task line,
//! the goal's way-points, the planner's state and the power as text, [`scene`]).
//!
//! Each view process takes one of the 16 subscriber slots of every topic (`ipc/LAYOUT.md`);
//! its clients (at most 8) share it. The protocol is spoken over `tungstenite` (synchronous,
//! no TLS) rather than the Foxglove SDK crate, which brings an async runtime and a larger build
//! for the small subset used here ([`protocol`]).
//!
//! ```no_run
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let ns = touchplan_ipc::Namespace::new("touchplan")?;
//! let view = touchplan_view::View::builder(ns).start()?;
//! println!("Foxglove: ws://{}", view.local_addr());
//! // ... until done ...
//! println!("{}", view.stop());
//! # Ok(()) }
//! ```

pub mod channels;
mod client;
pub mod hub;
pub mod protocol;
pub mod scene;
mod server;
pub mod tap;

pub use server::{View, ViewBuilder, ViewError, ViewSummary};
