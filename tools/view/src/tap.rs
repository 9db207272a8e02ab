//! The receiving thread: a pure iceoryx2 observer like the recorder. One type-erased subscriber
//! per registry topic, opened only when the service exists (it never creates one) and retried
//! until it does; every sample taken without waiting (iceoryx2's safe overflow: a slow view
//! only loses its own samples, a stage never waits for it). Of each publisher's samples at most
//! one per `period` becomes a frame (the registry's JSON form, stamped with the wall clock of
//! `header.t_produced_ns`); a joint state that does also gives `/tf` and `/joint_states`, a
//! planner status `/scene` (from the newest joint state, contact force, goal and relay state).

use crate::channels::{self, ChannelTable, topic_channel};
use crate::hub::{Frame, Hub};
use crate::scene::Scene;
use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::SyncSender;
use std::time::{Duration, Instant};
use touchplan_ipc::registry::{DynSubscriber, Open, RawSample, TOPICS, TopicInfo};
use touchplan_ipc::{
    ActiveGoal, ContactForce, IoxNode, IoxSettings, JointState, Namespace, PlannerStatus,
    RelayState, monotonic_ns,
};
use touchplan_record::tf::Transforms;
use touchplan_runtime::create_node;

/// What the receiving thread counted for one topic.
#[derive(Debug, Clone)]
pub struct TapStats {
    /// The topic.
    pub topic: &'static TopicInfo,
    /// Whether its service was found.
    pub opened: bool,
    /// Samples taken.
    pub received: u64,
    /// Samples that became frames (the rest were thinned out).
    pub forwarded: u64,
    /// Samples whose JSON form failed (counted, dropped).
    pub malformed: u64,
}

/// The receiving thread's settings.
pub(crate) struct TapConfig {
    pub namespace: Namespace,
    pub settings: IoxSettings,
    /// Minimum time between two frames of one publisher on one topic.
    pub period: Duration,
    /// Sleep between two polls.
    pub poll: Duration,
    /// How often to look for services that do not exist yet.
    pub retry: Duration,
}

struct Tap {
    sub: Option<DynSubscriber>,
    /// Receive time of the newest forwarded sample per publisher.
    last: HashMap<u128, u64>,
    stats: TapStats,
    warned: Option<String>,
}

struct Forward<'a> {
    hub: &'a Hub,
    table: &'a ChannelTable,
    transforms: Option<&'a Transforms>,
    scene: Option<Scene>,
    offset_ns: i128,
    period_ns: u64,
    buf: Vec<u8>,
}

impl Forward<'_> {
    fn wall(&self, mono_ns: u64) -> u64 {
        u64::try_from(i128::from(mono_ns) + self.offset_ns).unwrap_or(0)
    }

    fn emit(&self, channel: u32, time_ns: u64, payload: &[u8]) {
        self.hub.publish(Frame {
            channel,
            time_ns,
            payload: Arc::from(payload),
        });
    }

    fn sample(&mut self, tap: &mut Tap, sample: &RawSample, recv_ns: u64) {
        let due = tap
            .last
            .get(&sample.publisher_id())
            .is_none_or(|&t| recv_ns.saturating_sub(t) >= self.period_ns);
        if !due {
            return;
        }
        tap.last.insert(sample.publisher_id(), recv_ns);
        let h = sample.header();
        let wall = self.wall(if h.t_produced_ns != 0 {
            h.t_produced_ns
        } else {
            recv_ns
        });
        self.buf.clear();
        if sample.write_json(&mut self.buf).is_err() {
            tap.stats.malformed += 1;
            return;
        }
        tap.stats.forwarded += 1;
        self.emit(topic_channel(tap.stats.topic), wall, &self.buf);
        self.scene(sample, wall);
        let Some(js) = sample.get::<JointState>() else {
            return;
        };
        if let (Some(id), Some(tf)) = (self.table.tf, self.transforms)
            && let Some(v) = tf.of(&js, wall)
        {
            self.emit(id, wall, v.to_string().as_bytes());
        }
        if let (Some(id), Some(tf)) = (self.table.joint_states, self.transforms)
            && let Some(v) = channels::joint_states(&js, &tf.robot().joint_names, wall)
        {
            self.emit(id, wall, v.to_string().as_bytes());
        }
    }
}

impl Forward<'_> {
    /// Keeps the scene's inputs; a planner status draws it.
    fn scene(&mut self, sample: &RawSample, wall: u64) {
        let Some(scene) = &mut self.scene else {
            return;
        };
        if let Some(js) = sample.get::<JointState>() {
            scene.joints(js);
        } else if let Some(c) = sample.get::<ContactForce>() {
            scene.contact(c);
        } else if let Some(r) = sample.get::<RelayState>() {
            scene.relay(r);
        } else if let Some(g) = sample.get::<ActiveGoal>() {
            // The planner's planner/active_goal, or the supervisor's copy (supervisor/
            // active_goal), which a view started after the goal gets at once.
            scene.goal(g);
        } else if let (Some(s), Some(id)) = (sample.get::<PlannerStatus>(), self.table.scene) {
            let v = scene.update(&s, wall);
            self.emit(id, wall, v.to_string().as_bytes());
        }
    }
}

impl Tap {
    fn try_open(&mut self, node: &IoxNode, ns: &Namespace) {
        let t = self.stats.topic;
        // A small buffer: the view thins samples out anyway; safe overflow keeps the newest.
        let buffer = t.qos.subscriber_max_buffer.min(8);
        match t.subscribe(node, ns, buffer, Open::Existing) {
            Ok(Some(s)) => {
                tracing::debug!(service = %t.name(ns), "viewing");
                self.sub = Some(s);
                self.stats.opened = true;
            }
            Ok(None) => {}
            Err(e) => {
                let msg = e.to_string();
                if self.warned.as_deref() != Some(msg.as_str()) {
                    tracing::warn!("{msg} (retrying)");
                    self.warned = Some(msg);
                }
            }
        }
    }

    fn drain(&mut self, fwd: &mut Forward<'_>) {
        let Some(sub) = self.sub.take() else {
            return;
        };
        // Bounded per poll: a flood on one topic cannot starve the others.
        for _ in 0..4096 {
            match sub.receive() {
                Ok(Some(s)) => {
                    self.stats.received += 1;
                    fwd.sample(self, &s, monotonic_ns());
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::debug!(topic = self.stats.topic.key, "receive: {e}");
                    break;
                }
            }
        }
        self.sub = Some(sub);
    }
}

/// The receiving thread's loop; returns the per-topic counts.
pub(crate) fn receive_loop(
    cfg: TapConfig,
    table: Arc<ChannelTable>,
    transforms: Option<Transforms>,
    scene: Option<Scene>,
    hub: Arc<Hub>,
    stop: Arc<AtomicBool>,
    ready: SyncSender<Result<(), String>>,
) -> Vec<TapStats> {
    let node = match create_node("view", &cfg.settings) {
        Ok(n) => {
            let _ = ready.send(Ok(()));
            n
        }
        Err(e) => {
            let _ = ready.send(Err(e.to_string()));
            return Vec::new();
        }
    };
    drop(ready);
    let mut taps: Vec<Tap> = TOPICS
        .iter()
        .map(|t| Tap {
            sub: None,
            last: HashMap::new(),
            stats: TapStats {
                topic: t,
                opened: false,
                received: 0,
                forwarded: 0,
                malformed: 0,
            },
            warned: None,
        })
        .collect();
    let mut fwd = Forward {
        hub: &hub,
        table: &table,
        transforms: transforms.as_ref(),
        scene,
        offset_ns: touchplan_record::context::wall_clock_offset_ns(),
        period_ns: u64::try_from(cfg.period.as_nanos()).unwrap_or(u64::MAX),
        buf: Vec::with_capacity(4096),
    };
    let mut next_retry = Instant::now();
    while !stop.load(Ordering::Acquire) {
        let now = Instant::now();
        if now >= next_retry {
            for tap in taps.iter_mut().filter(|t| t.sub.is_none()) {
                tap.try_open(&node, &cfg.namespace);
            }
            next_retry = now + cfg.retry;
        }
        for tap in &mut taps {
            tap.drain(&mut fwd);
        }
        std::thread::sleep(cfg.poll);
    }
    taps.into_iter().map(|t| t.stats).collect()
}
