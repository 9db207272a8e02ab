//! Between the receiving thread and the client threads: every client has a bounded queue of
//! frames and the set of channels it subscribed to; [`Hub::publish`] offers a frame to each
//! subscriber without waiting (a full queue drops the frame and counts it for that client) and
//! keeps the newest frame of every channel for clients that subscribe later.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex, PoisonError};

/// One message of a channel, shared by every client it goes to.
#[derive(Debug, Clone)]
pub struct Frame {
    /// The channel id.
    pub channel: u32,
    /// Wall-clock time of the sample (ns since 1970).
    pub time_ns: u64,
    /// The encoded message (JSON).
    pub payload: Arc<[u8]>,
}

/// A client's side of the hub.
pub struct ClientPort {
    /// Its frames.
    pub rx: Receiver<Frame>,
    /// Its subscriptions, by channel id (index 0 unused).
    pub subscribed: Arc<Vec<AtomicBool>>,
    /// Frames dropped because its queue was full.
    pub dropped: Arc<AtomicU64>,
    id: u64,
}

impl ClientPort {
    /// Its id in the hub.
    pub fn id(&self) -> u64 {
        self.id
    }
}

struct Slot {
    id: u64,
    tx: SyncSender<Frame>,
    subscribed: Arc<Vec<AtomicBool>>,
    dropped: Arc<AtomicU64>,
}

/// What the hub counted.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct HubStats {
    /// Frames published, per channel id (index 0 unused).
    pub published: Vec<u64>,
    /// Frames queued for a client.
    pub queued: u64,
    /// Frames dropped at a full client queue.
    pub dropped: u64,
    /// Clients connected so far.
    pub clients: u64,
}

/// See the module documentation.
pub struct Hub {
    channels: usize,
    queue: usize,
    slots: Mutex<Vec<Slot>>,
    latest: Mutex<Vec<Option<Frame>>>,
    published: Vec<AtomicU64>,
    queued: AtomicU64,
    dropped: AtomicU64,
    next_id: AtomicU64,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl Hub {
    /// A hub for channel ids `1..=channels`, `queue` frames per client.
    pub fn new(channels: usize, queue: usize) -> Self {
        Self {
            channels,
            queue: queue.max(1),
            slots: Mutex::new(Vec::new()),
            latest: Mutex::new(vec![None; channels + 1]),
            published: (0..=channels).map(|_| AtomicU64::new(0)).collect(),
            queued: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            next_id: AtomicU64::new(1),
        }
    }

    /// A new client with no subscription.
    pub fn connect(&self) -> ClientPort {
        let (tx, rx) = sync_channel(self.queue);
        let subscribed: Arc<Vec<AtomicBool>> = Arc::new(
            (0..=self.channels)
                .map(|_| AtomicBool::new(false))
                .collect(),
        );
        let dropped = Arc::new(AtomicU64::new(0));
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        lock(&self.slots).push(Slot {
            id,
            tx,
            subscribed: subscribed.clone(),
            dropped: dropped.clone(),
        });
        ClientPort {
            rx,
            subscribed,
            dropped,
            id,
        }
    }

    /// Removes a client.
    pub fn disconnect(&self, id: u64) {
        lock(&self.slots).retain(|s| s.id != id);
    }

    /// Whether any client subscribes to `channel` (the receiving thread skips work otherwise).
    pub fn wanted(&self, channel: u32) -> bool {
        lock(&self.slots).iter().any(|s| {
            s.subscribed
                .get(channel as usize)
                .is_some_and(|b| b.load(Ordering::Relaxed))
        })
    }

    /// Offers `frame` to every subscriber of its channel without waiting and keeps it as the
    /// channel's newest.
    pub fn publish(&self, frame: Frame) {
        let c = frame.channel as usize;
        if c == 0 || c > self.channels {
            return;
        }
        self.published[c].fetch_add(1, Ordering::Relaxed);
        for s in lock(&self.slots).iter() {
            if !s.subscribed[c].load(Ordering::Relaxed) {
                continue;
            }
            match s.tx.try_send(frame.clone()) {
                Ok(()) => {
                    self.queued.fetch_add(1, Ordering::Relaxed);
                }
                Err(TrySendError::Full(_)) => {
                    s.dropped.fetch_add(1, Ordering::Relaxed);
                    self.dropped.fetch_add(1, Ordering::Relaxed);
                }
                Err(TrySendError::Disconnected(_)) => {}
            }
        }
        lock(&self.latest)[c] = Some(frame);
    }

    /// The newest frame of `channel`.
    pub fn latest(&self, channel: u32) -> Option<Frame> {
        lock(&self.latest).get(channel as usize).cloned().flatten()
    }

    /// The counts so far.
    pub fn stats(&self) -> HubStats {
        HubStats {
            published: self
                .published
                .iter()
                .map(|p| p.load(Ordering::Relaxed))
                .collect(),
            queued: self.queued.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
            clients: self.next_id.load(Ordering::Relaxed) - 1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(channel: u32, n: u8) -> Frame {
        Frame {
            channel,
            time_ns: u64::from(n),
            payload: Arc::from(vec![n]),
        }
    }

    #[test]
    fn frames_go_to_subscribers_only_and_a_full_queue_drops_and_counts() {
        let hub = Hub::new(3, 2);
        let a = hub.connect();
        let b = hub.connect();
        a.subscribed[1].store(true, Ordering::Relaxed);
        b.subscribed[2].store(true, Ordering::Relaxed);
        assert!(hub.wanted(1) && hub.wanted(2) && !hub.wanted(3));
        for n in 0..5 {
            hub.publish(frame(1, n));
        }
        hub.publish(frame(2, 9));
        hub.publish(frame(7, 1)); // no such channel: ignored
        // a got the first two (its queue holds 2), the other three were dropped, never waited.
        let got: Vec<u8> = a.rx.try_iter().map(|f| f.payload[0]).collect();
        assert_eq!(got, [0, 1]);
        assert_eq!(a.dropped.load(Ordering::Relaxed), 3);
        let got: Vec<u8> = b.rx.try_iter().map(|f| f.payload[0]).collect();
        assert_eq!(got, [9]);
        assert_eq!(hub.latest(1).map(|f| f.payload[0]), Some(4));
        let s = hub.stats();
        assert_eq!(
            (s.published[1], s.queued, s.dropped, s.clients),
            (5, 3, 3, 2)
        );
        hub.disconnect(a.id());
        assert!(!hub.wanted(1));
    }
}
