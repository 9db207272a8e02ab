//! The receiving thread: one type-erased subscriber per recorded registry topic, opened only
//! when the service exists (it never creates one, so it cannot pre-empt a stage's QoS) and
//! retried until it does; every sample copied into the queue without waiting (a full queue
//! drops and counts); losses counted per publisher from the headers' `seq`.

use crate::file::Envelope;
use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};
use std::time::{Duration, Instant};
use touchplan_ipc::ClockTick;
use touchplan_ipc::registry::{DynSubscriber, Open, TopicInfo};
use touchplan_ipc::{IoxNode, IoxSettings, Namespace, monotonic_ns};
use touchplan_runtime::create_node;
use touchplan_runtime::lockstep::{Acker, Follower};

/// What the receiving thread counted for one topic.
#[derive(Debug)]
pub(crate) struct RxStats {
    pub topic: &'static TopicInfo,
    pub received: u64,
    pub gaps: u64,
    pub dropped: u64,
    /// Newest `seq` per publisher (iceoryx2 unique publisher id).
    pub publishers: HashMap<u128, u64>,
    pub opened: bool,
    pub last_error: Option<String>,
}

impl RxStats {
    fn new(topic: &'static TopicInfo) -> Self {
        Self {
            topic,
            received: 0,
            gaps: 0,
            dropped: 0,
            publishers: HashMap::new(),
            opened: false,
            last_error: None,
        }
    }

    fn note(&mut self, msg: String, retrying: bool) {
        if self.last_error.as_deref() != Some(msg.as_str()) {
            if retrying {
                tracing::warn!("{msg} (retrying)");
            } else {
                tracing::warn!("{msg}");
            }
            self.last_error = Some(msg);
        }
    }
}

/// Whether the writer is gone (the receiving loop then ends).
struct Disconnected;

struct Tap {
    sub: Option<DynSubscriber>,
    stats: RxStats,
}

impl Tap {
    fn try_open(&mut self, node: &IoxNode, ns: &Namespace) {
        let t = self.stats.topic;
        // The largest buffer the contract allows: a recorder must not lose samples.
        match t.subscribe(node, ns, t.qos.subscriber_max_buffer, Open::Existing) {
            Ok(Some(s)) => {
                tracing::debug!(service = %t.name(ns), "recording");
                self.sub = Some(s);
                self.stats.opened = true;
            }
            Ok(None) => {}
            Err(e @ touchplan_ipc::ServiceError::QosMismatch { .. }) => {
                self.stats.note(format!("{e}: not recorded"), false);
            }
            Err(e) => self.stats.note(e.to_string(), true),
        }
    }

    /// Takes every sample that came and drops it (a lockstep recording begins at the run's
    /// start tick: what came before is the start-up's, whatever the host's timing).
    fn discard(&mut self) {
        if let Some(sub) = &self.sub {
            while let Ok(Some(_)) = sub.receive() {}
        }
    }

    fn drain(
        &mut self,
        tx: &SyncSender<Envelope>,
        live: &AtomicU64,
        wait_for_writer: bool,
    ) -> Result<(), Disconnected> {
        let Some(sub) = &self.sub else {
            return Ok(());
        };
        let stats = &mut self.stats;
        loop {
            let sample = match sub.receive() {
                Ok(Some(s)) => s,
                Ok(None) => return Ok(()),
                Err(e) => {
                    stats.last_error = Some(e.to_string());
                    return Ok(());
                }
            };
            let recv_ns = monotonic_ns();
            stats.received += 1;
            live.fetch_add(1, Ordering::Relaxed);
            let seq = sample.header().seq;
            if let Some(last) = stats.publishers.insert(sample.publisher_id(), seq)
                && seq > last + 1
            {
                stats.gaps += seq - last - 1;
            }
            let env = Envelope { recv_ns, sample };
            if wait_for_writer {
                // lockstep: the clock waits for the recorder, so the recorder may wait for its
                // writer (nothing is dropped; the pipeline goes as fast as the recording)
                tx.send(env).map_err(|_| Disconnected)?;
                continue;
            }
            match tx.try_send(env) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => stats.dropped += 1,
                Err(TrySendError::Disconnected(_)) => return Err(Disconnected),
            }
        }
    }
}

pub(crate) struct RxConfig {
    pub namespace: Namespace,
    pub topics: Vec<&'static TopicInfo>,
    pub settings: IoxSettings,
    pub poll: Duration,
    pub retry: Duration,
    /// An observer of the lockstep clock: its name, the virtual time to leave at (0: none yet),
    /// set when it has left.
    pub lockstep: Option<(String, Arc<AtomicU64>, Arc<AtomicBool>)>,
}

/// The recorder as an observer of the lockstep clock: after every done tick it drains every
/// subscriber once more (everything of that cycle was published before the tick) and then
/// acknowledges, so the pipeline never runs ahead of the recording and nothing is lost however
/// slow the host. At the start tick it opens every service that exists (all of the stages').
struct Observer {
    follower: Follower,
    acker: Acker,
    end_ns: Arc<AtomicU64>,
    left: Arc<AtomicBool>,
    started: bool,
}

fn drain_all(
    taps: &mut [Tap],
    tx: &SyncSender<Envelope>,
    live: &[AtomicU64],
    wait_for_writer: bool,
) -> Result<(), Disconnected> {
    for tap in taps.iter_mut() {
        tap.drain(tx, &live[tap.stats.topic.index()], wait_for_writer)?;
    }
    Ok(())
}

/// The receiving thread's loop; returns the per-topic counts.
pub(crate) fn receive_loop(
    cfg: RxConfig,
    tx: SyncSender<Envelope>,
    stop: Arc<AtomicBool>,
    live: Arc<Vec<AtomicU64>>,
    ready: SyncSender<Result<(), String>>,
) -> Vec<RxStats> {
    let node = match create_node("recorder", &cfg.settings) {
        Ok(n) => n,
        Err(e) => {
            let _ = ready.send(Err(e.to_string()));
            return Vec::new();
        }
    };
    let mut observer = match &cfg.lockstep {
        None => None,
        Some((name, end_ns, left)) => {
            let opened = Follower::open(&node, &cfg.namespace)
                .and_then(|f| Ok((f, Acker::open(&node, &cfg.namespace, name)?)));
            match opened {
                Ok((follower, acker)) => Some(Observer {
                    follower,
                    acker,
                    end_ns: end_ns.clone(),
                    left: left.clone(),
                    started: false,
                }),
                Err(e) => {
                    let _ = ready.send(Err(e.to_string()));
                    return Vec::new();
                }
            }
        }
    };
    let _ = ready.send(Ok(()));
    drop(ready);
    let lockstep = observer.is_some();
    let mut taps: Vec<Tap> = cfg
        .topics
        .iter()
        .map(|&t| Tap {
            sub: None,
            stats: RxStats::new(t),
        })
        .collect();
    let mut next_retry = Instant::now();
    'outer: loop {
        let stopping = stop.load(Ordering::Acquire);
        let now = Instant::now();
        let started = observer.as_ref().is_some_and(|o| o.started);
        if now >= next_retry && !started {
            for tap in taps.iter_mut().filter(|t| t.sub.is_none()) {
                tap.try_open(&node, &cfg.namespace);
            }
            next_retry = now + cfg.retry;
        }
        if lockstep && !started {
            // lockstep, before the start tick: nothing is recorded
            taps.iter_mut().for_each(Tap::discard);
        } else if !lockstep && drain_all(&mut taps, &tx, &live, false).is_err() {
            // (in lockstep the samples are taken at the done ticks only: the clock holds there)
            tracing::error!("the recorder's writer ended: stopping");
            break 'outer;
        }
        if let Some(o) = &mut observer {
            let mut done: Option<ClockTick> = None;
            loop {
                match o.follower.next_tick() {
                    Ok(Some(t)) if t.phase == ClockTick::DONE => done = Some(t),
                    Ok(Some(_)) => {}
                    Ok(None) => break,
                    Err(e) => {
                        tracing::error!("lockstep clock: {e}");
                        break;
                    }
                }
            }
            if let Some(t) = done {
                if !o.started {
                    // the start: every stage is up, so every service of the run exists now;
                    // what came before it is the start-up's (and the latched samples a new
                    // subscriber gets)
                    for tap in taps.iter_mut().filter(|t| t.sub.is_none()) {
                        tap.try_open(&node, &cfg.namespace);
                    }
                    taps.iter_mut().for_each(Tap::discard);
                    o.started = true;
                }
                if drain_all(&mut taps, &tx, &live, lockstep).is_err() {
                    tracing::error!("the recorder's writer ended: stopping");
                    break 'outer;
                }
                let end = o.end_ns.load(Ordering::Acquire);
                let leave = stopping || (end != 0 && t.header.t_cycle_ns >= end);
                let phase = if leave {
                    ClockTick::LEAVE
                } else {
                    ClockTick::DONE
                };
                if let Err(e) = o.acker.ack(t.header.cycle, phase) {
                    tracing::error!("lockstep clock: {e}");
                }
                if leave {
                    o.left.store(true, Ordering::Release);
                    break;
                }
            } else if stopping {
                let _ = o.acker.ack(0, ClockTick::LEAVE);
                o.left.store(true, Ordering::Release);
                break;
            }
            if let Err(e) = o.follower.wait(cfg.poll) {
                tracing::error!("lockstep clock: {e}");
                std::thread::sleep(cfg.poll);
            }
            continue;
        }
        if stopping {
            break;
        }
        std::thread::sleep(cfg.poll);
    }
    drop(tx);
    taps.into_iter().map(|t| t.stats).collect()
}
