//! # touchplan-probe: measuring tools
//!
//! - [`clock`]: runs touchplan's 1 kHz absolute timer beside Debian's `cyclictest` on the same
//!   machine in the same command, with and without SCHED_FIFO, and reports wake-up latency and
//!   period percentiles, overruns and the achieved rate (the physical limit of the 1 kHz loop).
//! - [`stats`]: percentiles over recorded samples.

pub mod clock;
pub mod stats;
