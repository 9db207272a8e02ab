//! [`Counters`]: what the bridge did, counted by whichever thread did it (atomics, no lock),
//! read by the stage thread into the `BridgeStatus` it publishes.

use std::sync::atomic::{AtomicU32, AtomicU64, Ordering::Relaxed};
use touchplan_ipc::{BridgeKey, BridgeStatus, MAX_BRIDGE_KEYS, write_text};

/// The counters of one key expression.
#[derive(Debug, Default)]
pub struct KeyCounters {
    /// Put on Zenoh.
    pub published: AtomicU64,
    /// Dropped: the queue was full.
    pub dropped: AtomicU64,
    /// Not due under the rate limit.
    pub skipped: AtomicU64,
}

/// Every counter of the bridge.
#[derive(Debug)]
pub struct Counters {
    /// Per key, in configuration order: (name, rate, counters).
    pub keys: Vec<(String, f64, KeyCounters)>,
    /// Gaps in the sequence numbers of what the bridge read.
    pub lost: AtomicU64,
    /// Remote writes received.
    pub remote_writes: AtomicU64,
    /// Remote writes to a key that is not writable.
    pub rejected_not_writable: AtomicU64,
    /// Remote writes that did not parse or validate.
    pub rejected_malformed: AtomicU64,
    /// Remote writes refused because the inbound queue was full.
    pub rejected_busy: AtomicU64,
    /// Goals relayed to the planner.
    pub goals_relayed: AtomicU64,
    /// Acknowledgements published.
    pub acks: AtomicU64,
    /// Acknowledgements dropped (queue full).
    pub acks_dropped: AtomicU64,
    /// Zenoh peers and routers connected.
    pub peers: AtomicU32,
    /// Whether the Zenoh session is open.
    pub session_open: std::sync::atomic::AtomicBool,
}

impl Counters {
    /// Counters for these keys (`(name, rate_hz)`).
    pub fn new(keys: impl IntoIterator<Item = (String, f64)>) -> Self {
        Self {
            keys: keys
                .into_iter()
                .map(|(n, r)| (n, r, KeyCounters::default()))
                .collect(),
            lost: AtomicU64::new(0),
            remote_writes: AtomicU64::new(0),
            rejected_not_writable: AtomicU64::new(0),
            rejected_malformed: AtomicU64::new(0),
            rejected_busy: AtomicU64::new(0),
            goals_relayed: AtomicU64::new(0),
            acks: AtomicU64::new(0),
            acks_dropped: AtomicU64::new(0),
            peers: AtomicU32::new(0),
            session_open: std::sync::atomic::AtomicBool::new(false),
        }
    }

    /// Every refused remote write.
    pub fn rejected(&self) -> u64 {
        self.rejected_not_writable.load(Relaxed)
            + self.rejected_malformed.load(Relaxed)
            + self.rejected_busy.load(Relaxed)
    }

    /// Dropped samples, every key.
    pub fn dropped(&self) -> u64 {
        self.keys.iter().map(|k| k.2.dropped.load(Relaxed)).sum()
    }

    /// The status sample (header left for the publisher to stamp).
    pub fn status(&self) -> BridgeStatus {
        let mut s = BridgeStatus {
            count: self.keys.len().min(MAX_BRIDGE_KEYS) as u32,
            peers: self.peers.load(Relaxed),
            dropped: self.dropped(),
            lost: self.lost.load(Relaxed),
            remote_writes: self.remote_writes.load(Relaxed),
            rejected: self.rejected(),
            goals_relayed: self.goals_relayed.load(Relaxed),
            acks: self.acks.load(Relaxed),
            ..Default::default()
        };
        for (slot, (name, rate, c)) in s.keys.iter_mut().zip(&self.keys) {
            let mut k = BridgeKey {
                rate_hz: *rate,
                published: c.published.load(Relaxed),
                dropped: c.dropped.load(Relaxed),
                skipped: c.skipped.load(Relaxed),
                ..Default::default()
            };
            write_text(&mut k.name, name);
            s.published += k.published;
            *slot = k;
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_status_sums_the_keys() {
        let c = Counters::new([
            ("joint_state:json".into(), 100.0),
            ("joint_state:ros2".into(), 100.0),
        ]);
        c.keys[0].2.published.fetch_add(5, Relaxed);
        c.keys[1].2.published.fetch_add(3, Relaxed);
        c.keys[1].2.dropped.fetch_add(2, Relaxed);
        c.rejected_malformed.fetch_add(1, Relaxed);
        c.rejected_not_writable.fetch_add(2, Relaxed);
        let s = c.status();
        assert_eq!((s.published, s.dropped, s.rejected), (8, 2, 3));
        assert_eq!(s.keys().len(), 2);
        assert_eq!(s.keys()[1].key_name(), "joint_state:ros2");
        assert_eq!(s.keys()[1].dropped, 2);
    }
}
