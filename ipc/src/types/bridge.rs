//! The Zenoh bridge's counters: [`BridgeStatus`] with one [`BridgeKey`] per key expression.

use super::*;
use crate::contract::contract;
use iceoryx2::prelude::ZeroCopySend;

contract! {
    /// One key expression the Zenoh bridge publishes on (inside [`BridgeStatus`]).
    pub struct BridgeKey as "touchplan.BridgeKey.v1" {
        /// `<topic key>:<encoding>` (`joint_state:json`, `joint_state:ros2`), UTF-8, zero padded.
        #[json(text)]
        pub name: [u8; STAGE_NAME_LEN],
        /// The configured rate limit (Hz; 0 = every sample).
        pub rate_hz: f64,
        /// Samples put on this key.
        pub published: u64,
        /// Samples dropped for this key: the bridge's bounded queue was full (a slow network
        /// or peer); the pipeline never waits for it.
        pub dropped: u64,
        /// Samples of the topic read from iceoryx2 but not due under the rate limit.
        pub skipped: u64,
    }
}

contract! {
    /// The Zenoh bridge's counters (bridge stage, every 100 ms): what it published, dropped and
    /// refused. `touchplan status` shows them.
    pub struct BridgeStatus as "touchplan.BridgeStatus.v1" {
        /// Sample header.
        pub header: Header,
        /// Entries used in `keys`.
        pub count: u32,
        /// Zenoh sessions (peers and routers) connected right now.
        pub peers: u32,
        /// Samples put on Zenoh, every key.
        pub published: u64,
        /// Samples dropped (bridge queue full), every key.
        pub dropped: u64,
        /// Samples the bridge's own iceoryx2 queues lost (gaps in the sequence numbers).
        pub lost: u64,
        /// Remote writes received (any key under the namespace).
        pub remote_writes: u64,
        /// Remote writes refused: not writable, malformed, or the inbound queue full.
        pub rejected: u64,
        /// Goals relayed to `planner/goal`.
        pub goals_relayed: u64,
        /// Acknowledgements published back.
        pub acks: u64,
        /// Per key, in configuration order.
        #[json(count = count)]
        pub keys: [BridgeKey; MAX_BRIDGE_KEYS],
    }
}

impl BridgeKey {
    /// The key's name (`joint_state:json`).
    pub fn key_name(&self) -> &str {
        read_text(&self.name)
    }
}

impl BridgeStatus {
    /// The keys in use.
    pub fn keys(&self) -> &[BridgeKey] {
        &self.keys[..(self.count as usize).min(MAX_BRIDGE_KEYS)]
    }
}
