//! The network thread: the Zenoh session and everything on it. It takes samples and
//! acknowledgements from the [`crate::outbound::OutQueue`], encodes them (registry JSON, ROS 2
//! CDR) and puts them; Zenoh's own runtime threads run the sockets and the subscriber callbacks
//! of the inbound goals, which check a goal and hand it to the stage thread through a bounded
//! queue (full: refused as busy). Nothing here ever holds up the stage thread.
//!
//! A session that cannot be opened (an endpoint in use, a certificate missing) is retried every
//! second while the stage runs on, Degraded; samples meanwhile are dropped and counted.

use crate::acks::{Ack, AckStatus, Source};
use crate::config::{GoalsConfig, Output, Ros2Config};
use crate::counters::Counters;
use crate::inbound;
use crate::outbound::{Job, OutQueue, OutReceiver};
use crate::ros2::msgs::{Encoder, RosType, wall_offset_ns};
use crate::ros2::rmw::{self, EntityKind, RosNode};
use crate::ros2::type_hash::type_hash;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::mpsc::{SyncSender, TrySendError};
use std::time::{Duration, Instant};
use touchplan_ipc::TaskGoal;
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::sample::Locality;

/// History depth in the ROS 2 QoS of the bridge's publishers and subscription.
pub const ROS_DEPTH: u32 = 10;

/// A goal for the stage thread to relay.
#[derive(Debug, Clone, Copy)]
pub struct GoalIn {
    /// The goal (header to be stamped on publication).
    pub goal: TaskGoal,
    /// Where it came from.
    pub source: Source,
}

/// What the network thread needs.
pub struct NetSetup {
    /// The Zenoh configuration, checked.
    pub zenoh: zenoh::Config,
    /// Express publications.
    pub express: bool,
    /// What a publication does when a peer does not keep up.
    pub congestion: CongestionControl,
    /// The touchplan namespace.
    pub namespace: String,
    /// The outputs.
    pub outputs: Vec<Output>,
    /// ROS 2 naming.
    pub ros2: Ros2Config,
    /// The joint names.
    pub joint_names: Vec<String>,
    /// Inbound goals.
    pub goals: GoalsConfig,
    /// Counters.
    pub counters: Arc<Counters>,
    /// The queue's receiving side.
    pub rx: OutReceiver,
    /// The queue's sending side (for the callbacks' refusals).
    pub queue: OutQueue,
    /// Goals to the stage thread.
    pub goal_tx: SyncSender<GoalIn>,
    /// Set by the stage thread to end.
    pub stop: Arc<AtomicBool>,
}

/// The key prefix of the namespace's plain keys.
pub fn prefix(namespace: &str) -> String {
    format!("touchplan/{namespace}")
}

/// The plain key of a registry topic.
pub fn json_key(namespace: &str, suffix: &str) -> String {
    format!("{}/{suffix}", prefix(namespace))
}

/// The key goals come in on.
pub fn goal_key(namespace: &str) -> String {
    json_key(namespace, "planner/goal")
}

/// The key of a goal's acknowledgements.
pub fn ack_key(namespace: &str, goal_id: u64) -> String {
    json_key(namespace, &format!("planner/goal_ack/{goal_id}"))
}

struct RosOut {
    ty: RosType,
    key: usize,
    publisher: zenoh::pubsub::Publisher<'static>,
    gid: [u8; 16],
    seq: i64,
}

struct OutputPubs {
    json: Option<(usize, zenoh::pubsub::Publisher<'static>)>,
    ros: Option<RosOut>,
    contact: usize,
}

/// Everything declared on an open session; dropped (undeclared) with it.
struct Declared {
    outputs: Vec<OutputPubs>,
    _tokens: Vec<zenoh::liveliness::LivelinessToken>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

/// Starts the network thread.
pub fn spawn(setup: NetSetup) -> std::io::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new()
        .name("bridge-net".into())
        .spawn(move || run(setup))
}

fn run(s: NetSetup) {
    let mut last_warn: Option<Instant> = None;
    let session = loop {
        if s.stop.load(Relaxed) {
            return;
        }
        match zenoh::open(s.zenoh.clone()).wait() {
            Ok(session) => break session,
            Err(e) => {
                if last_warn.is_none_or(|t| t.elapsed() > Duration::from_secs(30)) {
                    tracing::warn!("cannot open the Zenoh session (retrying every second): {e}");
                    last_warn = Some(Instant::now());
                }
                drain_for(&s, Duration::from_secs(1));
            }
        }
    };
    let declared = match declare(&s, &session) {
        Ok(d) => d,
        Err(e) => {
            // Declarations on an open session fail only for a key Zenoh refuses; the keys
            // are checked at start, so this is a bug or a resource limit: keep draining.
            tracing::error!("cannot declare on the Zenoh session: {e}");
            while !s.stop.load(Relaxed) {
                drain_for(&s, Duration::from_secs(1));
            }
            return;
        }
    };
    s.counters.session_open.store(true, Relaxed);
    tracing::info!(zid = %session.zid(), "Zenoh session open");
    serve(&s, &session, declared);
    s.counters.session_open.store(false, Relaxed);
    if let Err(e) = session.close().wait() {
        tracing::debug!("closing the Zenoh session: {e}");
    }
}

/// Without a session: take the jobs and drop them (counted) for `d`.
fn drain_for(s: &NetSetup, d: Duration) {
    let end = Instant::now() + d;
    while Instant::now() < end && !s.stop.load(Relaxed) {
        match s.rx.next(Duration::from_millis(50)) {
            Some(Job::Sample { output, .. }) => {
                s.rx.done(output);
                if let Some(o) = s.outputs.get(output) {
                    let first = first_key(&s.outputs, output);
                    for k in &s.counters.keys[first..first + o.key_count()] {
                        k.2.dropped.fetch_add(1, Relaxed);
                    }
                }
            }
            Some(Job::Ack { .. }) => {
                s.rx.ack_done();
                s.counters.acks_dropped.fetch_add(1, Relaxed);
            }
            None => {}
        }
    }
}

/// The counter index of an output's first key.
pub fn first_key(outputs: &[Output], output: usize) -> usize {
    outputs[..output].iter().map(Output::key_count).sum()
}

fn ros_node(s: &NetSetup, session: &zenoh::Session) -> RosNode {
    RosNode {
        domain_id: s.ros2.domain_id,
        zid: session.zid().to_string(),
        node_id: 0,
        namespace: s.ros2.namespace.clone(),
        name: s.ros2.node.clone(),
        enclave: "/".into(),
    }
}

fn declare(s: &NetSetup, session: &zenoh::Session) -> zenoh::Result<Declared> {
    let node = ros_node(s, session);
    let mut tokens = Vec::new();
    let any_ros = s.outputs.iter().any(|o| o.ros2.is_some()) || s.goals.ros2.is_some();
    if any_ros {
        tokens.push(session.liveliness().declare_token(node.token()).wait()?);
    }
    let mut entity = 0u32;
    let mut outputs = Vec::with_capacity(s.outputs.len());
    let mut key = 0usize;
    for o in &s.outputs {
        let json = if o.json {
            let p = session
                .declare_publisher(json_key(&s.namespace, o.topic.suffix))
                .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
                .congestion_control(s.congestion)
                .express(s.express)
                .wait()?;
            key += 1;
            Some((key - 1, p))
        } else {
            None
        };
        let ros = match &o.ros2 {
            Some((topic, ty)) => {
                entity += 1;
                let hash = type_hash(ty.name()).unwrap_or_default();
                let ep = node.endpoint(EntityKind::Publisher, entity, topic, *ty, &hash, ROS_DEPTH);
                let publisher = session
                    .declare_publisher(ep.key.clone())
                    .congestion_control(s.congestion)
                    .express(s.express)
                    .wait()?;
                tokens.push(
                    session
                        .liveliness()
                        .declare_token(ep.token.clone())
                        .wait()?,
                );
                tracing::info!(key = %ep.key, "ROS 2 publisher");
                key += 1;
                Some(RosOut {
                    ty: *ty,
                    key: key - 1,
                    publisher,
                    gid: rmw::gid(&ep.token),
                    seq: 0,
                })
            }
            None => None,
        };
        outputs.push(OutputPubs {
            json,
            ros,
            contact: o.contact,
        });
    }
    let mut subscribers = Vec::new();
    subscribers.push(declare_catch_all(s, session)?);
    if s.goals.enabled {
        if s.goals.json {
            subscribers.push(declare_json_goals(s, session)?);
        }
        if let Some(topic) = &s.goals.ros2 {
            entity += 1;
            let ty = RosType::PointStamped;
            let hash = type_hash(ty.name()).unwrap_or_default();
            let ep = node.endpoint(
                EntityKind::Subscription,
                entity,
                topic,
                ty,
                &hash,
                ROS_DEPTH,
            );
            tokens.push(
                session
                    .liveliness()
                    .declare_token(ep.token.clone())
                    .wait()?,
            );
            subscribers.push(declare_ros_goals(s, session, ep.key.clone())?);
            tracing::info!(key = %ep.key, "ROS 2 goal subscription");
        }
    }
    Ok(Declared {
        outputs,
        _tokens: tokens,
        _subscribers: subscribers,
    })
}

/// What every inbound callback shares.
#[derive(Clone)]
struct Inbound {
    counters: Arc<Counters>,
    queue: OutQueue,
    goal_tx: SyncSender<GoalIn>,
}

impl Inbound {
    fn new(s: &NetSetup) -> Self {
        Self {
            counters: s.counters.clone(),
            queue: s.queue.clone(),
            goal_tx: s.goal_tx.clone(),
        }
    }

    fn reject(&self, goal_id: u64, source: Source, why: String) {
        let ack = Ack {
            goal_id,
            source,
            status: AckStatus::Rejected(why),
        };
        self.queue
            .ack(goal_id, ack.to_json(touchplan_ipc::monotonic_ns()));
    }

    fn take(&self, parsed: Result<TaskGoal, inbound::Refusal>, source: Source) {
        self.counters.remote_writes.fetch_add(1, Relaxed);
        match parsed {
            Ok(goal) => match self.goal_tx.try_send(GoalIn { goal, source }) {
                Ok(()) => {}
                Err(TrySendError::Full(g) | TrySendError::Disconnected(g)) => {
                    self.counters.rejected_busy.fetch_add(1, Relaxed);
                    self.reject(
                        g.goal.goal_id,
                        source,
                        "busy: the bridge's goal queue is full".into(),
                    );
                }
            },
            Err(r) => {
                self.counters.rejected_malformed.fetch_add(1, Relaxed);
                tracing::debug!(goal_id = r.goal_id, "remote goal refused: {}", r.reason);
                self.reject(r.goal_id, source, r.reason);
            }
        }
    }
}

fn payload(sample: &zenoh::sample::Sample) -> std::borrow::Cow<'_, [u8]> {
    sample.payload().to_bytes()
}

/// Every remote write under the namespace that is not a writable key: counted and refused.
fn declare_catch_all(
    s: &NetSetup,
    session: &zenoh::Session,
) -> zenoh::Result<zenoh::pubsub::Subscriber<()>> {
    let inbound = Inbound::new(s);
    let goal_key = goal_key(&s.namespace);
    let writable_goals = s.goals.enabled && s.goals.json;
    let last_log = Arc::new(AtomicU64::new(0));
    session
        .declare_subscriber(format!("{}/**", prefix(&s.namespace)))
        .allowed_origin(Locality::Remote)
        .callback(move |sample| {
            let key = sample.key_expr().as_str();
            if writable_goals && key == goal_key {
                return; // the goal subscriber's
            }
            inbound.counters.remote_writes.fetch_add(1, Relaxed);
            inbound.counters.rejected_not_writable.fetch_add(1, Relaxed);
            let now = touchplan_ipc::monotonic_ns();
            if now.saturating_sub(last_log.swap(now, Relaxed)) > 1_000_000_000 {
                tracing::warn!(key, "remote write refused: not writable");
            }
            if key == goal_key {
                let id = inbound::json_goal_id(&payload(&sample));
                inbound.reject(
                    id,
                    Source::Json,
                    "remote goals are not enabled (bridge configuration [goals] enabled = false)"
                        .into(),
                );
            }
        })
        .wait()
}

fn declare_json_goals(
    s: &NetSetup,
    session: &zenoh::Session,
) -> zenoh::Result<zenoh::pubsub::Subscriber<()>> {
    let inbound = Inbound::new(s);
    session
        .declare_subscriber(goal_key(&s.namespace))
        .allowed_origin(Locality::Remote)
        .callback(move |sample| {
            let parsed = inbound::goal_from_json(&payload(&sample));
            inbound.take(parsed, Source::Json);
        })
        .wait()
}

fn declare_ros_goals(
    s: &NetSetup,
    session: &zenoh::Session,
    key: String,
) -> zenoh::Result<zenoh::pubsub::Subscriber<()>> {
    let inbound = Inbound::new(s);
    let frame = s.ros2.frame_id.clone();
    let max_speed = s.goals.max_speed;
    let counter = Arc::new(AtomicU64::new(1));
    session
        .declare_subscriber(key)
        .allowed_origin(Locality::Remote)
        .callback(move |sample| {
            let parsed = inbound::goal_from_point(&payload(&sample), &frame, max_speed, || {
                counter.fetch_add(1, Relaxed)
            });
            inbound.take(parsed, Source::Ros2);
        })
        .wait()
}

fn serve(s: &NetSetup, session: &zenoh::Session, mut d: Declared) {
    let mut encoder = Encoder::new(&s.ros2.frame_id, s.joint_names.clone());
    let mut json = Vec::with_capacity(4096);
    let mut cdr = Vec::with_capacity(1024);
    let mut last_peers = Instant::now() - Duration::from_secs(1);
    let mut last_clock = Instant::now();
    let mut last_error: Option<Instant> = None;
    while !s.stop.load(Relaxed) {
        if last_peers.elapsed() >= Duration::from_millis(500) {
            let info = session.info();
            let n = info.peers_zid().wait().count() + info.routers_zid().wait().count();
            s.counters.peers.store(n as u32, Relaxed);
            last_peers = Instant::now();
        }
        if last_clock.elapsed() >= Duration::from_secs(10) {
            encoder.refresh_clock();
            last_clock = Instant::now();
        }
        let Some(job) = s.rx.next(Duration::from_millis(50)) else {
            continue;
        };
        let failed = match job {
            Job::Sample { output, sample } => {
                let r = publish(
                    s,
                    &mut d.outputs[output],
                    &encoder,
                    &sample,
                    &mut json,
                    &mut cdr,
                );
                s.rx.done(output);
                r
            }
            Job::Ack { goal_id, json } => {
                s.rx.ack_done();
                let r = session
                    .put(ack_key(&s.namespace, goal_id), json)
                    .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
                    // ahead of the samples in Zenoh's own queues, never dropped by it
                    .priority(zenoh::qos::Priority::InteractiveHigh)
                    .congestion_control(zenoh::qos::CongestionControl::Block)
                    .wait();
                match r {
                    Ok(()) => {
                        s.counters.acks.fetch_add(1, Relaxed);
                        None
                    }
                    Err(e) => Some(e),
                }
            }
        };
        if let Some(e) = failed
            && last_error.is_none_or(|t| t.elapsed() > Duration::from_secs(5))
        {
            tracing::warn!("a Zenoh publication failed: {e}");
            last_error = Some(Instant::now());
        }
    }
}

fn publish(
    s: &NetSetup,
    o: &mut OutputPubs,
    encoder: &Encoder,
    sample: &touchplan_ipc::registry::RawSample,
    json: &mut Vec<u8>,
    cdr: &mut Vec<u8>,
) -> Option<zenoh::Error> {
    let mut failed = None;
    if let Some((key, p)) = &o.json {
        json.clear();
        let c = &s.counters.keys[*key].2;
        match sample.write_json(json) {
            Ok(()) => match p.put(json.as_slice()).wait() {
                Ok(()) => {
                    c.published.fetch_add(1, Relaxed);
                }
                Err(e) => {
                    c.dropped.fetch_add(1, Relaxed);
                    failed = Some(e);
                }
            },
            Err(e) => {
                c.dropped.fetch_add(1, Relaxed);
                failed = Some(e.into());
            }
        }
    }
    if let Some(r) = &mut o.ros {
        let c = &s.counters.keys[r.key].2;
        if encoder.encode(r.ty, sample, o.contact, cdr) {
            r.seq += 1;
            let wall = touchplan_ipc::monotonic_ns() as i64 + wall_offset_ns();
            let att = rmw::attachment(r.seq, wall, &r.gid);
            match r.publisher.put(cdr.as_slice()).attachment(&att[..]).wait() {
                Ok(()) => {
                    c.published.fetch_add(1, Relaxed);
                }
                Err(e) => {
                    c.dropped.fetch_add(1, Relaxed);
                    failed = Some(e);
                }
            }
        } else {
            c.dropped.fetch_add(1, Relaxed);
        }
    }
    failed
}
