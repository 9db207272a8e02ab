//! # touchplan-ethercat: the 1 kHz cycle master
//!
//! The ethercat stage is touchplan's only clock (DESIGN.md, "Data flow, one cycle"): at tick k
//! it applies the planner's `JointCommand` k-1 to the joint drives (CiA 402, cyclic synchronous
//! velocity or position), exchanges the process data with the bus, and publishes `JointState` k
//! followed by the cycle event.
//!
//! - [`config`]: the stage's TOML configuration (the drive table it names is the drive
//!   contract's, `touchplan_drive`, which the simulator reads too);
//! - [`limits`]: the drives matched to the robot model's joints and their limits;
//! - [`pdo`]: the process-data image of all drives and its working counter;
//! - [`startup`]: a drive's PRE-OP configuration (SDO and register writes);
//! - [`cia402`]: the drive state machine, main-device side;
//! - [`cycle`]: one cycle as a pure struct (deadline, hold, limits, mapping, bus loss and the
//!   enable inhibit after it);
//! - [`stage`]: the stage's logic per tick, two halves around the bus exchange (the cycle, the
//!   power-on after a bus loss, the heartbeat's error code and state), no clock, no iceoryx2;
//! - [`ports`]: the stage binary's wiring: cycle timer, backend, subscriptions, publications;
//! - [`clock`]: the cycle timer, steerable to follow the distributed clock;
//! - [`errors`]: the heartbeat's error codes;
//! - [`backend`]: the bus behind one trait: `sim` (iceoryx2, protocol in [`backend::sim`]) and
//!   `ethercrab` (a real MainDevice: start-up through our own TX/RX loop over ethercrab's
//!   `PduTx`/`PduRx`, our own cyclic frame, re-initialisation of a lost bus, DC phase lock).
pub mod backend;
pub mod cia402;
pub mod clock;
pub mod config;
pub mod cycle;
pub mod errors;
pub mod limits;
pub mod pdo;
pub mod ports;
pub mod stage;
pub mod startup;
