//! # touchplan-ethercat: the 1 kHz cycle master
//!
//! The ethercat stage is touchplan's only clock (DESIGN.md, "Data flow, one cycle"): at tick k
//! it applies the planner's `JointCommand` k-1 to the joint drives (CiA 402, cyclic synchronous
//! velocity or position), exchanges the process data with the bus, and publishes `JointState` k
//! followed by the cycle event.
//!
//! - [`config`]: the stage's TOML configuration and the drive table shared with the simulator;
//! - [`scaling`]: SI <-> drive counts;
//! - [`pdo`]: the process-data image laid out from the PDO mapping;
//! - [`cia402`]: the drive state machine, main-device side;
//! - [`cycle`]: one cycle as a pure struct (deadline, hold, limits, mapping);
//! - [`backend`]: the bus behind one trait: `sim` (iceoryx2, protocol in [`backend::sim`]) and
//!   `ethercrab` (a real MainDevice).
pub mod backend;
pub mod cia402;
pub mod config;
pub mod cycle;
pub mod pdo;
pub mod scaling;
