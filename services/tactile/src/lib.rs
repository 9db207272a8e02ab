//! touchplan-tactile: turns the tactile module's CAN frames into the external wrench on the
//! cover of link 4 (paper Sec. III-B..D, eqs. (1)-(5)).
//!
//! The module (Schuetz et al.) is a rigid cover on an outer frame, held to an inner frame by
//! eight one-axis force sensors (0..20 N, compression only). A microcontroller samples them
//! with two AD converters and sends two CAN frames per reading, every < 4 ms.
//!
//! The pipeline, one reading at a time, without allocation:
//!
//! 1. a [`CanSource`](source::CanSource) yields [`RawFrame`]s ([`SocketCanSource`](source::SocketCanSource)
//!    on target, [`CandumpReplay`](source::CandumpReplay) of a log, the sim bus in the stage);
//! 2. the [`Decoder`] checks each frame (error/RTR/FD/extended, id, length, CRC-8, rolling
//!    counter) and pairs the two halves into a [`Reading`] of 8 ADC counts; the format is
//!    documented in [`wire`];
//! 3. the [`WrenchEstimator`] calibrates the counts into sensor forces and computes F_res,
//!    tau_res (eqs. (1), (2)), the gravity-compensated external force F_sen and torque tau_p
//!    (eqs. (3), (4)), the line point r_hat (eq. (5)), the contact point on the cover (eq. (7),
//!    [`contact_point`]) and saturation flags: a [`Wrench`];
//! 4. [`Staleness`] says when the newest reading is too old.
//!
//! [`stage::TactileStage`] is the tactile stage's cycle ([`touchplan_runtime::cycle::CycleStep`]:
//! frames and the joint state in, samples out, no iceoryx2, no clock); [`ports`] wires the
//! stage binary's frame source and publisher to it.
//!
//! The module's geometry and calibration live in `config/tactile/link4.toml`, loaded into a
//! validated [`Module`]. The simulator uses the inverse direction, [`SensorModel`]: a load
//! on the cover -> sensor forces -> noisy quantized counts -> frames via
//! [`WireFormat::encode`].
//!
//! ```
//! use nalgebra::Rotation3;
//! use rand::SeedableRng;
//! use touchplan_tactile::{Decoder, Load, Module, SensorModel, WrenchEstimator};
//!
//! let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/tactile/link4.toml");
//! let module = Module::load(path.as_ref())?;
//! let level = Rotation3::identity();
//!
//! // Simulator side: 4 N along -y at a point on the cover's side.
//! let load = Load::force_at([0.0, -4.0, 0.0].into(), [0.03, 0.05, 0.0].into());
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
//! let reading = SensorModel::new(&module).synthesize(&load, &level, 0, &mut rng)?;
//! let frames = module.wire_format().encode_reading(&reading)?;
//!
//! // Stage side.
//! let mut decoder = Decoder::new(module.wire_format());
//! let estimator = WrenchEstimator::new(&module);
//! decoder.push(&frames[0])?;
//! let reading = decoder.push(&frames[1])?.expect("complete");
//! let wrench = estimator.estimate(&reading, &level)?;
//! assert!((wrench.force - load.force).norm() < 0.1);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![forbid(unsafe_code)]

pub mod config;
pub mod contact_point;
pub mod frame;
pub mod module;
pub mod ports;
pub mod setup;
pub mod sim;
pub mod source;
pub mod stage;
pub mod staleness;
pub mod wire;
pub mod wrench;

pub use config::{ConfigError, ContactMode, ModuleConfig};
pub use frame::{RawFrame, candump_line};
pub use module::Module;
pub use sim::{Load, SensorForces, SensorModel};
pub use staleness::Staleness;
pub use wire::{DecodeStats, Decoder, FrameError, Reading, WireFormat};
pub use wrench::{Tare, TareOffsets, Wrench, WrenchError, WrenchEstimator, line_point};
