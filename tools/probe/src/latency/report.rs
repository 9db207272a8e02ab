//! What `touchplan-probe latency` reports (its JSON keys: tools/probe/README.md).

use super::matcher::{CommandCounts, Matcher};
use super::{END_TO_END, HEADLINE, HOPS};
use crate::hist::Histogram;
use serde::Serialize;
use touchplan_ipc::StageState;
use touchplan_ipc::registry::TOPICS;

/// Percentiles of one latency (microseconds).
#[derive(Debug, Clone, Serialize)]
pub struct LatencyStats {
    /// The key (see [`HOPS`], [`END_TO_END`]).
    pub name: String,
    /// The stage whose work the hop is (hops only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stage: Option<String>,
    /// Matched samples.
    pub count: u64,
    /// Median (us).
    pub p50_us: Option<f64>,
    /// 99th percentile (us).
    pub p99_us: Option<f64>,
    /// 99.9th percentile (us).
    pub p999_us: Option<f64>,
    /// Largest (us).
    pub max_us: Option<f64>,
    /// Mean (us).
    pub mean_us: Option<f64>,
}

impl LatencyStats {
    fn of(name: &str, stage: Option<&str>, h: &Histogram) -> Self {
        let us = |v: f64| v.is_finite().then_some(v / 1e3);
        let some = h.count() > 0;
        Self {
            name: name.to_string(),
            stage: stage.map(str::to_string),
            count: h.count(),
            p50_us: us(h.percentile(0.5)),
            p99_us: us(h.percentile(0.99)),
            p999_us: us(h.percentile(0.999)),
            max_us: some.then(|| h.max() as f64 / 1e3),
            mean_us: us(h.mean()),
        }
    }
}

/// One topic's traffic.
#[derive(Debug, Clone, Serialize)]
pub struct TopicStats {
    /// Key (the registry's, see [`TOPICS`]).
    pub name: String,
    /// The full iceoryx2 service name.
    pub service: String,
    /// Samples seen.
    pub count: u64,
    /// Rate from the producers' stamps (Hz).
    pub rate_hz: Option<f64>,
    /// Samples lost (sequence gaps).
    pub gaps: u64,
    /// Publisher restarts (sequence went back).
    pub restarts: u64,
}

/// One stage's health and memory.
#[derive(Debug, Clone, Serialize)]
pub struct StageStats {
    /// Stage name (heartbeat).
    pub name: String,
    /// Process id (newest heartbeat).
    pub pid: u32,
    /// State of the newest heartbeat.
    pub state: String,
    /// Heartbeats seen.
    pub heartbeats: u64,
    /// Heartbeats lost (sequence gaps).
    pub heartbeat_gaps: u64,
    /// New instances seen (restarts).
    pub restarts: u64,
    /// Cycles done during the run.
    pub cycles: u64,
    /// Deadline misses during the run (delta of the heartbeat counter).
    pub deadline_misses: u64,
    /// Worst compute time of a cycle (us, since the instance started).
    pub worst_compute_us: f64,
    /// VmRSS (KiB) at the end (or when last readable).
    pub rss_kib: Option<u64>,
    /// Largest VmRSS seen during the run (KiB).
    pub rss_max_kib: Option<u64>,
    /// VmHWM, the process's peak RSS since it started (KiB).
    pub rss_peak_kib: Option<u64>,
}

/// Everything `touchplan-probe latency` reports.
#[derive(Debug, Clone, Serialize)]
pub struct LatencyReport {
    /// The namespace observed.
    pub namespace: String,
    /// Observation time (s).
    pub duration_s: f64,
    /// How often the subscribers were drained (us).
    pub poll_us: u64,
    /// The key of the headline latency in `end_to_end`.
    pub headline: String,
    /// Where `applied` comes from: `process_data_out` (sim backend) or `joint_state`.
    pub applied_source: String,
    /// Per hop, in pipeline order.
    pub hops: Vec<LatencyStats>,
    /// From the tick of cycle k.
    pub end_to_end: Vec<LatencyStats>,
    /// Age of the newest valid tactile sample in a contact force (its publication minus the
    /// tactile sample's): sensor-rate staleness, not a hop.
    pub tactile_age: LatencyStats,
    /// Age of the contact force the planner stepped with (its status's publication minus the
    /// force's): the filter runs in parallel, so usually one cycle.
    pub force_age: LatencyStats,
    /// Planner steps by the lag of their contact force behind the joint state, in cycles:
    /// `[0, 1, 2, 3 or more, none (stale)]`.
    pub force_lag: [u64; 5],
    /// Per topic.
    pub topics: Vec<TopicStats>,
    /// Joint-command outcomes.
    pub commands: CommandCounts,
    /// Deadline misses during the run: the joint states' counter, and the sum over stages.
    pub deadline_misses: DeadlineMisses,
    /// Per stage (heartbeats), in order of first heartbeat.
    pub stages: Vec<StageStats>,
    /// Samples that arrived after their cycle was finalized (not matched).
    pub late_samples: u64,
    /// Times the cycle numbering jumped and matching started over.
    pub matching_resets: u64,
}

/// Deadline misses during the run.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct DeadlineMisses {
    /// Delta of `JointState::deadline_misses` (the ethercat stage: command missing at a tick).
    pub joint_state: u64,
    /// Runs of consecutive joint states with new misses: one stall that costs several ticks is
    /// one episode (as it is one late sample for cyclictest).
    pub episodes: u64,
    /// Sum of the stages' heartbeat counters' deltas.
    pub stages_total: u64,
}

impl Matcher {
    /// The report of what was seen (`service` names each topic key's full service name).
    pub fn report(
        &self,
        namespace: &str,
        duration_s: f64,
        poll_us: u64,
        service: impl Fn(usize) -> String,
    ) -> LatencyReport {
        let stages: Vec<StageStats> = self
            .stages()
            .map(|e| StageStats {
                name: e.name().to_string(),
                pid: e.pid,
                state: StageState::from_code(e.last.state)
                    .map_or("unknown", StageState::as_str)
                    .to_string(),
                heartbeats: e.heartbeats,
                heartbeat_gaps: e.gaps,
                restarts: e.restarts,
                cycles: e.cycles_delta(),
                deadline_misses: e.misses_delta(),
                worst_compute_us: e.worst_compute_ns as f64 / 1e3,
                rss_kib: e.rss_kib,
                rss_max_kib: e.rss_max_kib,
                rss_peak_kib: e.rss_peak_kib,
            })
            .collect();
        LatencyReport {
            namespace: namespace.to_string(),
            duration_s,
            poll_us,
            headline: HEADLINE.to_string(),
            applied_source: if self.applied_from_pdo {
                "process_data_out"
            } else {
                "joint_state"
            }
            .to_string(),
            hops: HOPS
                .iter()
                .zip(&self.hops)
                .map(|((n, s), h)| LatencyStats::of(n, Some(s), h))
                .collect(),
            end_to_end: END_TO_END
                .iter()
                .zip(&self.end_to_end)
                .map(|(n, h)| LatencyStats::of(n, None, h))
                .collect(),
            tactile_age: LatencyStats::of("tactile_sample->contact_force", None, &self.tactile_age),
            force_age: LatencyStats::of("contact_force->planner_step", None, &self.force_age),
            force_lag: self.force_lag,
            topics: TOPICS
                .iter()
                .enumerate()
                .map(|(i, n)| {
                    let t = &self.topics[i];
                    TopicStats {
                        name: n.key.to_string(),
                        service: service(i),
                        count: t.count,
                        rate_hz: Some(t.rate_hz()).filter(|r| r.is_finite()),
                        gaps: t.gaps,
                        restarts: t.restarts,
                    }
                })
                .collect(),
            commands: self.commands,
            deadline_misses: DeadlineMisses {
                joint_state: self.joint_state_misses(),
                episodes: self.js_episodes,
                stages_total: stages.iter().map(|s| s.deadline_misses).sum(),
            },
            stages,
            late_samples: self.late,
            matching_resets: self.resets,
        }
    }
}
