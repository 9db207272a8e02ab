//! [`OutQueue`]: the one way from the stage thread to the network thread, bounded per output.
//! [`OutQueue::offer`] never blocks: when an output already has `queue` samples waiting (the
//! network or a peer is slow, or absent), the sample is dropped and counted for each of the
//! output's keys. The stage thread, and so the pipeline, never waits for the network.
//! Acknowledgements have a queue of their own that the network thread empties first: a
//! client's answer never waits behind the samples a slow link has backed up.

use crate::counters::Counters;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use touchplan_ipc::registry::RawSample;

/// Acknowledgements that may wait for the network.
pub const ACK_QUEUE: usize = 64;

/// Work for the network thread. A sample travels by value: the channel's slots are allocated
/// once, so handing one over allocates nothing.
#[allow(clippy::large_enum_variant)]
pub enum Job {
    /// A sample of output `output`, to publish in each of its encodings.
    Sample {
        /// Index of the output (configuration order).
        output: usize,
        /// The sample (a copy).
        sample: RawSample,
    },
    /// An acknowledgement, to put on the goal's ack key.
    Ack {
        /// The goal's id (the key's last part).
        goal_id: u64,
        /// The JSON text.
        json: String,
    },
}

/// The sending side (cheap to clone: Zenoh callbacks hold one for their refusals).
#[derive(Clone)]
pub struct OutQueue {
    tx: SyncSender<Job>,
    ack_tx: SyncSender<Job>,
    waiting: Arc<Vec<AtomicUsize>>,
    caps: Arc<Vec<usize>>,
    /// Counter index of each output's first key, and its key count.
    keys: Arc<Vec<(usize, usize)>>,
    counters: Arc<Counters>,
}

/// The receiving side (the network thread).
pub struct OutReceiver {
    rx: Receiver<Job>,
    ack_rx: Receiver<Job>,
    waiting: Arc<Vec<AtomicUsize>>,
}

/// How often a wait for samples looks for an acknowledgement in between.
const ACK_POLL: std::time::Duration = std::time::Duration::from_millis(1);

impl OutReceiver {
    /// The next job within `timeout`.
    /// Acknowledgements first: one waiting is taken before any sample.
    pub fn next(&self, timeout: std::time::Duration) -> Option<Job> {
        let end = std::time::Instant::now() + timeout;
        loop {
            if let Ok(a) = self.ack_rx.try_recv() {
                return Some(a);
            }
            let left = end.saturating_duration_since(std::time::Instant::now());
            match self.rx.recv_timeout(left.min(ACK_POLL)) {
                Ok(j) => return Some(j),
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    return self.ack_rx.try_recv().ok();
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) if left.is_zero() => return None,
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            }
        }
    }

    /// A sample job of `output` is done (published or given up).
    pub fn done(&self, output: usize) {
        if let Some(w) = self.waiting.get(output) {
            w.fetch_sub(1, Ordering::AcqRel);
        }
    }

    /// An acknowledgement job is done.
    pub fn ack_done(&self) {
        if let Some(w) = self.waiting.last() {
            w.fetch_sub(1, Ordering::AcqRel);
        }
    }
}

/// A queue for outputs with these capacities and `(first counter, key count)` each.
pub fn out_queue(
    caps: Vec<usize>,
    keys: Vec<(usize, usize)>,
    counters: Arc<Counters>,
) -> (OutQueue, OutReceiver) {
    let total: usize = caps.iter().sum::<usize>();
    let (tx, rx) = sync_channel(total.max(1));
    let (ack_tx, ack_rx) = sync_channel(ACK_QUEUE);
    // One more waiting count for the acknowledgements.
    let waiting: Arc<Vec<AtomicUsize>> =
        Arc::new((0..=caps.len()).map(|_| AtomicUsize::new(0)).collect());
    (
        OutQueue {
            tx,
            ack_tx,
            waiting: waiting.clone(),
            caps: Arc::new(caps),
            keys: Arc::new(keys),
            counters,
        },
        OutReceiver {
            rx,
            ack_rx,
            waiting,
        },
    )
}

impl OutQueue {
    fn reserve(&self, slot: usize, cap: usize) -> bool {
        let w = &self.waiting[slot];
        let mut n = w.load(Ordering::Acquire);
        loop {
            if n >= cap {
                return false;
            }
            match w.compare_exchange_weak(n, n + 1, Ordering::AcqRel, Ordering::Acquire) {
                Ok(_) => return true,
                Err(now) => n = now,
            }
        }
    }

    fn count_drop(&self, output: usize) {
        let (first, n) = self.keys[output];
        for k in &self.counters.keys[first..first + n] {
            k.2.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Hands a sample of `output` to the network thread, or drops it (counted) when the
    /// output's queue is full. Never blocks.
    pub fn offer(&self, output: usize, sample: &RawSample) -> bool {
        if !self.reserve(output, self.caps[output]) {
            self.count_drop(output);
            return false;
        }
        match self.tx.try_send(Job::Sample {
            output,
            sample: *sample,
        }) {
            Ok(()) => true,
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.waiting[output].fetch_sub(1, Ordering::AcqRel);
                self.count_drop(output);
                false
            }
        }
    }

    /// Hands an acknowledgement to the network thread, or drops it (counted). Never blocks.
    pub fn ack(&self, goal_id: u64, json: String) -> bool {
        let slot = self.caps.len();
        if !self.reserve(slot, ACK_QUEUE) {
            self.counters.acks_dropped.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        match self.ack_tx.try_send(Job::Ack { goal_id, json }) {
            Ok(()) => true,
            Err(_) => {
                self.waiting[slot].fetch_sub(1, Ordering::AcqRel);
                self.counters.acks_dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use touchplan_ipc::{JointState, registry, topics};

    #[test]
    fn a_full_output_drops_and_counts_per_key_and_never_blocks() {
        let counters = Arc::new(Counters::new([
            ("joint_state:json".into(), 0.0),
            ("joint_state:ros2".into(), 0.0),
            ("contact_force:json".into(), 0.0),
        ]));
        let (q, rx) = out_queue(vec![3, 2], vec![(0, 2), (2, 1)], counters.clone());
        let t = registry::info(&topics::JOINT_STATE).expect("registry");
        let s = RawSample::new(t, &JointState::default()).expect("sample");
        let t0 = std::time::Instant::now();
        let kept = (0..100).filter(|_| q.offer(0, &s)).count();
        assert!(t0.elapsed() < std::time::Duration::from_secs(1));
        assert_eq!(kept, 3);
        use std::sync::atomic::Ordering::Relaxed;
        assert_eq!(counters.keys[0].2.dropped.load(Relaxed), 97);
        assert_eq!(counters.keys[1].2.dropped.load(Relaxed), 97);
        assert_eq!(counters.keys[2].2.dropped.load(Relaxed), 0);
        // The other output still has room: one full output does not starve another.
        assert!(q.offer(1, &s));
        // The network thread takes one: room for one more.
        let Some(Job::Sample { output, .. }) = rx.next(std::time::Duration::from_millis(10)) else {
            panic!("a job");
        };
        rx.done(output);
        assert!(q.offer(0, &s));
        assert!(!q.offer(0, &s));
        assert!(q.ack(1, "{}".into()));
    }

    #[test]
    fn an_acknowledgement_overtakes_the_samples_waiting() {
        let counters = Arc::new(Counters::new([("joint_state:json".into(), 0.0)]));
        let (q, rx) = out_queue(vec![8], vec![(0, 1)], counters);
        let t = registry::info(&topics::JOINT_STATE).expect("registry");
        let s = RawSample::new(t, &JointState::default()).expect("sample");
        for _ in 0..8 {
            assert!(q.offer(0, &s));
        }
        assert!(q.ack(7, "{}".into()));
        let d = std::time::Duration::from_millis(10);
        assert!(matches!(rx.next(d), Some(Job::Ack { goal_id: 7, .. })));
        rx.ack_done();
        for _ in 0..8 {
            assert!(matches!(rx.next(d), Some(Job::Sample { output: 0, .. })));
            rx.done(0);
        }
        // Nothing left: the wait ends at its timeout.
        let t0 = std::time::Instant::now();
        assert!(rx.next(d).is_none());
        assert!(t0.elapsed() >= d);
    }
}
