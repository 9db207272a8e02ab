//! # touchplan-drive: the drive contract
//!
//! One job: the vocabulary both sides of the drive bus share, so that the ethercat stage (the
//! main device) and the simulator (the drives) cannot disagree on it:
//!
//! - [`objects`]: the CiA 402 / CiA 301 object dictionary the project uses (indices, sizes);
//! - [`cia402`]: statusword and controlword bits, controlword commands, the drive states
//!   decoded from a statusword, the modes of operation;
//! - [`pdo`]: a drive's PDO mapping (RxPDO / TxPDO entries);
//! - [`image`]: a drive's process-data image laid out from its mapping (encode / decode);
//! - [`axis_io`]: one axis's cyclic process data (outputs, inputs) in drive units;
//! - [`subdevice`]: the bus topology: which SubDevice a drive is, couplers and I/O terminals;
//! - [`table`], [`validate`]: the drive table `config/ethercat/drives.toml`, loaded and
//!   validated;
//! - [`scaling`]: SI joint values <-> drive counts;
//! - [`error`]: the loading errors (file, key, reason).
//!
//! It links no bus: no ethercrab, no socket, no iceoryx2 port.
#![forbid(unsafe_code)]

pub mod axis_io;
pub mod cia402;
pub mod error;
pub mod image;
pub mod objects;
pub mod pdo;
pub mod scaling;
pub mod subdevice;
pub mod table;
pub mod validate;

pub use axis_io::{AxisInputs, AxisOutputs};
pub use cia402::{DriveState, OperatingMode};
pub use error::ConfigError;
pub use image::DriveImage;
pub use pdo::{Assignment, PdoEntry, PdoMapping};
pub use scaling::Scaling;
pub use subdevice::{Selector, SubDeviceConfig, SubDeviceKind};
pub use table::{BusTable, DriveConfig, load_bus, load_drives, parse_bus, parse_drives};
