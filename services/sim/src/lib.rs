//! touchplan-sim: the hardware below the buses, for a desk (DESIGN.md "sim").
//!
//! One job: answer every bus exchange of the ethercat stage as the robot would, and send what
//! the tactile module would send. Slaved to the exchanges (one `ProcessDataOut` = one 1 ms
//! physics step, no clock of its own), so a run is bit-for-bit repeatable for a seed.
//!
//! - [`drive`]: CiA 402 drives (device side): state machine, CSV/CSP, first-order lag, hard
//!   stops, velocity limits, encoder quantization, injectable faults, process-data watchdog;
//! - [`band`]: the paper's elastic obstacle, a pretensioned vertical band, c_p ~ 60 N/m;
//! - the tactile module through `touchplan_tactile`'s `SensorModel` (the inverse of eqs.
//!   (1)-(4)) and its CAN wire format, one reading every 4th exchange;
//! - [`relay`]: the power relay with its dead-man timeout;
//! - [`Sim`]: all of it, one [`Sim::step`] per exchange, plus [`Sim::control`] for
//!   `SimControl` (loads and fault injection);
//! - [`stage::SimStage`]: the sim stage's cycle ([`touchplan_runtime::cycle::CycleStep`]), one
//!   exchange a step; [`ports`]: the stage binary's iceoryx2 wiring of it;
//! - [`config`]: `config/sim/*.toml`, the scene `config/scenes/*.toml` and the shared files.
//!
//! ```
//! use touchplan_ipc::ProcessDataOut;
//! use touchplan_sim::{Sim, SimConfig};
//! let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
//! let cfg = SimConfig::load_with_base(
//!     std::path::Path::new(root).join("config/sim/default.toml"), root)?;
//! let mut sim = Sim::new(&cfg, 7)?;
//! let mut out = ProcessDataOut { count: 9, ..Default::default() };
//! out.header.cycle = 1;
//! let (answer, can) = sim.step(&out, 1_000_000);
//! assert_eq!(answer.header.cycle, 1);
//! assert_eq!(answer.working_counter, 27);
//! assert_eq!(can.frames().len(), 2); // the first exchange carries a reading
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod band;
pub mod config;
pub mod drive;
pub mod ports;
pub mod relay;
mod sim;
pub mod stage;

pub use band::{Band, BandContact};
pub use config::{ConfigError, PowerMode, SimConfig};
pub use drive::{Drive, DriveParams, State};
pub use relay::Relay;
pub use sim::{CanBurst, CanStats, CoverForce, DT, Sim, SimError};
