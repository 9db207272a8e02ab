//! # touchplan-probe: measuring tools
//!
//! - [`clock`]: runs touchplan's 1 kHz absolute timer beside Debian's `cyclictest` on the same
//!   machine in the same command, with and without SCHED_FIFO, and reports wake-up latency and
//!   period percentiles, overruns and the achieved rate (the physical limit of the 1 kHz loop).
//! - [`latency`]: a pure observer of a live namespace: per-hop and end-to-end latency of the
//!   1 kHz pipeline from the samples' headers, topic rates and gaps, deadline misses, RSS.
//! - [`ping`]: round trip of one iceoryx2 hop (event-driven and busy-polling) beside Unix
//!   sockets with the same payload, against a responder process.
//! - [`hist`]: a fixed-size log-linear histogram (O(1) record, no allocation).
//! - [`stats`]: percentiles over recorded samples.

pub mod clock;
pub mod hist;
pub mod latency;
pub mod ping;
pub mod stats;
