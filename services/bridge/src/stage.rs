//! The stage thread: the bridge's only iceoryx2 user. Every `poll_us` (its own absolute timer;
//! it is no listener of any stage's event, so no stage notifies it) it drains the subscribers
//! of the configured topics, keeps the samples that are trusted (from the producer stage's
//! instance) and due under each output's rate limit, and offers them to the network thread's
//! bounded queue (full: dropped, counted). It relays the goals the network thread checked to
//! `planner/goal` with its own publisher (alive as long as the bridge), follows the planner's
//! answers and queues the acknowledgements, and publishes `bridge/status` every 100 ms.
//!
//! Nothing in this loop waits for the network: the only hand-over is a non-blocking offer.
//! The stage reports Degraded while the Zenoh session is not open or while it dropped samples
//! in the last second, Running otherwise.

use crate::acks::{Ack, AckStatus, AckTracker};
use crate::config::Output;
use crate::counters::Counters;
use crate::network::GoalIn;
use crate::outbound::OutQueue;
use crate::rate::RateLimit;
use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::mpsc::Receiver;
use std::time::Duration;
use touchplan_ipc::registry::{DynSubscriber, Open};
use touchplan_ipc::trust::Trust;
use touchplan_ipc::{StageState, monotonic_ns, topics};
use touchplan_runtime::{PeriodicTimer, Stage, Wake};

/// How often `bridge/status` is published.
pub const STATUS_PERIOD_NS: u64 = 100_000_000;
/// How often a topic that does not exist yet is looked for.
const REOPEN_PERIOD_NS: u64 = 1_000_000_000;

/// What the stage loop needs.
pub struct StageSetup {
    /// The stage (created, heartbeating).
    pub stage: Stage,
    /// The outputs.
    pub outputs: Vec<Output>,
    /// Drain period (us).
    pub poll_us: u64,
    /// The network queue.
    pub queue: OutQueue,
    /// Counters.
    pub counters: Arc<Counters>,
    /// Goals from the network thread (`None`: remote goals are off).
    pub goals: Option<Receiver<GoalIn>>,
    /// Acknowledgement timeout (ns).
    pub ack_timeout_ns: u64,
}

struct Input {
    sub: Option<DynSubscriber>,
    limit: RateLimit,
    last_seq: Option<(u128, u64)>,
    first_key: usize,
}

/// Runs the stage until SIGTERM/SIGINT.
pub fn run(mut s: StageSetup) -> anyhow::Result<()> {
    use anyhow::Context;
    let ns = s.stage.namespace().clone();
    let timer =
        PeriodicTimer::new(Duration::from_micros(s.poll_us)).context("the bridge's poll timer")?;
    s.stage.attach(&timer)?;
    let node = s.stage.node();
    let mut trust = Trust::open(node, &ns)?;
    let mut status = topics::BRIDGE_STATUS.publisher(node, &ns)?;
    let (mut goal_pub, planner) = match &s.goals {
        Some(_) => (
            Some(topics::TASK_GOAL.publisher(node, &ns)?),
            Some(topics::PLANNER_STATUS.subscriber(node, &ns, 16)?),
        ),
        None => (None, None),
    };
    let mut inputs: Vec<Input> = s
        .outputs
        .iter()
        .enumerate()
        .map(|(i, o)| Input {
            sub: None,
            limit: RateLimit::new(o.period_ns),
            last_seq: None,
            first_key: crate::network::first_key(&s.outputs, i),
        })
        .collect();
    let mut tracker = AckTracker::new(s.ack_timeout_ns);
    let mut next_open = 0u64;
    let mut next_status = 0u64;
    let mut drops_seen = 0u64;
    let mut last_drop_ns = 0u64;
    let mut announced = vec![false; inputs.len()];
    s.stage.ready()?;
    tracing::info!(
        outputs = s.outputs.len(),
        goals = s.goals.is_some(),
        "bridge stage ready"
    );
    let queue = s.queue.clone();
    let counters = s.counters.clone();
    let emit = |a: Ack| {
        let json = a.to_json(monotonic_ns());
        queue.ack(a.goal_id, json);
    };
    loop {
        match s.stage.wait(None)? {
            Wake::Terminate(sig) => {
                tracing::info!(sig, "terminating");
                break;
            }
            Wake::Deadline => continue,
            Wake::Ready(_) => {}
        }
        timer.try_tick()?;
        let started = s.stage.begin_cycle();
        let now = monotonic_ns();
        trust.refresh()?;
        if now >= next_open {
            next_open = now + REOPEN_PERIOD_NS;
            for (i, (input, o)) in inputs.iter_mut().zip(&s.outputs).enumerate() {
                if input.sub.is_none() {
                    input.sub = o.topic.subscribe(
                        s.stage.node(),
                        &ns,
                        o.topic.qos.subscriber_max_buffer,
                        Open::Existing,
                    )?;
                    if input.sub.is_some() && !announced[i] {
                        announced[i] = true;
                        tracing::info!(topic = o.topic.key, "reading");
                    }
                }
            }
        }
        for (i, input) in inputs.iter_mut().enumerate() {
            let Some(sub) = &input.sub else { continue };
            let o = &s.outputs[i];
            while let Some(sample) = sub.receive()? {
                if !trust.admits(o.topic.producer, sample.origin_pid()) {
                    continue;
                }
                let h = sample.header();
                let publisher = sample.publisher_id();
                if let Some((p, seq)) = input.last_seq
                    && p == publisher
                    && h.seq > seq + 1
                {
                    counters.lost.fetch_add(h.seq - seq - 1, Relaxed);
                }
                input.last_seq = Some((publisher, h.seq));
                if input.limit.due(h.t_produced_ns) {
                    queue.offer(i, &sample);
                } else {
                    for k in &counters.keys[input.first_key..input.first_key + o.key_count()] {
                        k.2.skipped.fetch_add(1, Relaxed);
                    }
                }
            }
        }
        if let (Some(rx), Some(publisher)) = (&s.goals, &mut goal_pub) {
            if let Some(p) = &planner {
                p.for_each_trusted(&trust, |st| tracker.status(st, emit))?;
            }
            while let Ok(g) = rx.try_recv() {
                publisher.send(g.goal)?;
                let sent = monotonic_ns();
                counters.goals_relayed.fetch_add(1, Relaxed);
                tracker.relayed(g.goal.goal_id, g.source, sent);
                emit(Ack {
                    goal_id: g.goal.goal_id,
                    source: g.source,
                    status: AckStatus::Relayed,
                });
                tracing::info!(
                    goal_id = g.goal.goal_id,
                    source = g.source.as_str(),
                    "goal relayed"
                );
            }
            tracker.tick(now, emit);
        }
        if now >= next_status {
            next_status = now + STATUS_PERIOD_NS;
            status.send(counters.status())?;
            let drops = counters.dropped();
            if drops > drops_seen {
                drops_seen = drops;
                last_drop_ns = now;
            }
            let open = counters.session_open.load(Relaxed);
            let dropping = last_drop_ns > 0 && now - last_drop_ns < 1_000_000_000;
            s.stage.set_state(if open && !dropping {
                StageState::Running
            } else {
                StageState::Degraded
            });
        }
        s.stage.end_cycle(started, 0, false);
    }
    s.stage.shutdown();
    Ok(())
}
