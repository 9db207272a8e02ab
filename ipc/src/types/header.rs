//! [`Header`]: carried first by every sample.

use crate::contract::contract;
use iceoryx2::prelude::ZeroCopySend;

contract! {
    /// Carried first by every sample: enough for latency tools to need nothing else.
    pub struct Header as "touchplan.Header.v1" {
        /// Per-publisher sequence number, +1 per sample, from 0.
        pub seq: u64,
        /// The 1 kHz cycle this sample belongs to (the ethercat stage's tick count); 0 where a
        /// sample is not tied to a cycle.
        pub cycle: u64,
        /// CLOCK_MONOTONIC at the start of that cycle (ns).
        pub t_cycle_ns: u64,
        /// CLOCK_MONOTONIC when the sample was produced, just before sending (ns).
        pub t_produced_ns: u64,
    }
}
