//! Latency of live traffic: a pure observer of a running namespace.
//!
//! The observer has its own iceoryx2 node with subscribers only (never a publisher, never a
//! listener or notifier, so no stage does any extra work for it beyond delivering one more
//! sample to a subscriber queue). It reads the [`Header`](touchplan_ipc::Header) of every
//! sample and matches samples of the same 1 kHz cycle k:
//!
//! ```text
//! tick k ──> process_data_out k ──> process_data_in k ──> joint_state k ──> contact_force k
//!   (ethercat)                (sim)                 (ethercat)         (filter)
//!        ──> joint_command k ──> applied: the exchange k' (normally k+1) whose joint state says
//!             (planner)          cmd_cycle = k and cmd_t_produced_ns = the command's t_produced
//! ```
//!
//! Each arrow is a *hop* (the difference of the two samples' `t_produced_ns`; the first one
//! starts at the cycle's `t_cycle_ns`). *End-to-end* latencies start at the tick of cycle k; the
//! headline is [`HEADLINE`], tick k to joint command k published, which must stay below one
//! period for the command to be applied at tick k+1. All stamps are CLOCK_MONOTONIC, comparable
//! across the processes of one machine.
//!
//! Matching needs no allocation per sample: [`Matcher`] keeps a fixed ring of [`RING`] cycle
//! slots; a cycle is *finalized* (its hops recorded into fixed-size [`Histogram`]s) once the
//! newest cycle seen is [`LAG`] cycles further, so samples may arrive in any order within
//! 100 ms. Samples for an already finalized cycle are counted as `late`.

use crate::hist::Histogram;
use serde::Serialize;
use touchplan_ipc::{
    Contact, ContactForce, Heartbeat, JointCommand, JointState, ProcessDataIn, ProcessDataOut,
    STAGE_NAME_LEN, StageState, TactileSample, read_name,
};

/// Cycle slots held for matching (a power of two).
pub const RING: usize = 512;
/// A cycle is finalized when the newest cycle seen is this many cycles further.
pub const LAG: u64 = 100;
/// Stages whose heartbeats are tracked at most.
pub const MAX_STAGES: usize = 16;

/// The hops, in pipeline order (keys of the JSON output).
pub const HOPS: [(&str, &str); 6] = [
    ("cycle_start->process_data_out", "ethercat"),
    ("process_data_out->process_data_in", "sim"),
    ("process_data_in->joint_state", "ethercat"),
    ("joint_state->contact_force", "filter"),
    ("contact_force->joint_command", "planner"),
    ("joint_command->applied", "ethercat"),
];
/// The end-to-end latencies, all from the tick of cycle k (keys of the JSON output).
pub const END_TO_END: [&str; 4] = [
    "cycle_start->joint_state",
    "cycle_start->contact_force",
    "cycle_start->joint_command",
    "cycle_start->applied",
];
/// The headline latency.
pub const HEADLINE: &str = "cycle_start->joint_command";
const HEADLINE_INDEX: usize = 2;

/// The observed topics (keys of the JSON output).
pub const TOPICS: [&str; 8] = [
    "joint_state",
    "process_data_out",
    "process_data_in",
    "tactile",
    "contact_force",
    "joint_command",
    "planner_status",
    "heartbeat",
];

/// Index of a topic in [`TOPICS`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(usize)]
pub enum TopicId {
    /// `ethercat/joint_state`.
    JointState = 0,
    /// `bus/process_data_out`.
    ProcessDataOut = 1,
    /// `bus/process_data_in`.
    ProcessDataIn = 2,
    /// `tactile/sample`.
    Tactile = 3,
    /// `filter/contact_force`.
    ContactForce = 4,
    /// `planner/joint_command`.
    JointCommand = 5,
    /// `planner/status`.
    PlannerStatus = 6,
    /// `health/heartbeat` (sequence gaps per stage).
    Heartbeat = 7,
}

#[derive(Debug, Clone, Copy, Default)]
struct Slot {
    /// 0 = empty (cycle numbers start at 1).
    cycle: u64,
    t_cycle: u64,
    pdo_out: u64,
    pdi: u64,
    js: u64,
    cf: u64,
    cf_t_cycle: u64,
    tactile_src: u64,
    jc: u64,
    jc_t_cycle: u64,
    applied_in: u64,
    applied_cmd_t: u64,
}

/// Per-topic counters.
#[derive(Debug, Clone, Copy, Default)]
pub struct TopicCounter {
    /// Samples seen (produced after the start).
    pub count: u64,
    /// Samples missing by sequence number (lost in a full queue or not delivered).
    pub gaps: u64,
    /// Sequence numbers that went backwards (the publisher restarted).
    pub restarts: u64,
    last_seq: Option<u64>,
    first_t: u64,
    last_t: u64,
}

impl TopicCounter {
    fn see(&mut self, seq: u64, t: u64) {
        match self.last_seq {
            Some(l) if seq > l + 1 => self.gaps += seq - l - 1,
            Some(l) if seq <= l => self.restarts += 1,
            _ => {}
        }
        self.last_seq = Some(seq);
        if self.count == 0 {
            self.first_t = t;
        }
        self.last_t = self.last_t.max(t);
        self.count += 1;
    }

    /// Rate from the producers' stamps (Hz; NaN with fewer than two samples).
    pub fn rate_hz(&self) -> f64 {
        if self.count < 2 || self.last_t <= self.first_t {
            return f64::NAN;
        }
        (self.count - 1) as f64 / ((self.last_t - self.first_t) as f64 / 1e9)
    }
}

/// One stage, from its heartbeats.
#[derive(Debug, Clone, Copy)]
pub struct StageEntry {
    name: [u8; STAGE_NAME_LEN],
    /// Process id of the newest heartbeat.
    pub pid: u32,
    /// Heartbeats seen.
    pub heartbeats: u64,
    /// Heartbeats missing by sequence number.
    pub gaps: u64,
    /// Instances seen beyond the first (a new pid or a sequence restart).
    pub restarts: u64,
    first: Heartbeat,
    /// The newest heartbeat.
    pub last: Heartbeat,
    acc_cycles: u64,
    acc_misses: u64,
    /// Peak compute time over the run (ns; worst_compute_ns of the instances).
    pub worst_compute_ns: u64,
    /// VmRSS (KiB) at the newest reading.
    pub rss_kib: Option<u64>,
    /// VmHWM (KiB, peak RSS) at the newest reading.
    pub rss_peak_kib: Option<u64>,
    /// Largest VmRSS seen (KiB).
    pub rss_max_kib: Option<u64>,
}

impl StageEntry {
    /// The stage name.
    pub fn name(&self) -> &str {
        read_name(&self.name)
    }
    /// Cycles done during the run.
    pub fn cycles_delta(&self) -> u64 {
        self.acc_cycles + self.last.cycles.saturating_sub(self.first.cycles)
    }
    /// Deadline misses counted during the run.
    pub fn misses_delta(&self) -> u64 {
        self.acc_misses
            + self
                .last
                .deadline_misses
                .saturating_sub(self.first.deadline_misses)
    }
}

/// Outcome counts of the joint commands seen.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct CommandCounts {
    /// Joint commands finalized.
    pub seen: u64,
    /// Applied at tick k+1 (in time).
    pub applied_next_cycle: u64,
    /// Applied at a later tick (late: the ethercat stage held the previous one meanwhile).
    pub applied_later: u64,
    /// Never named by a joint state (too late or superseded; or the joint state was lost).
    pub not_applied: u64,
}

/// Matches the samples of each cycle and accumulates every statistic. Allocates only in
/// [`Matcher::new`].
pub struct Matcher {
    start_ns: u64,
    ring: Box<[Slot; RING]>,
    started: bool,
    next_final: u64,
    newest: u64,
    /// One histogram per [`HOPS`] entry (ns).
    pub hops: [Histogram; 6],
    /// One histogram per [`END_TO_END`] entry (ns).
    pub end_to_end: [Histogram; 4],
    /// Age of the newest tactile sample a contact force used (ns).
    pub tactile_age: Histogram,
    /// Per [`TOPICS`] entry.
    pub topics: [TopicCounter; 8],
    /// Joint-command outcomes.
    pub commands: CommandCounts,
    /// Samples for a cycle that was already finalized.
    pub late: u64,
    /// The cycle numbering jumped (ethercat restarted or a long stall): matching restarted.
    pub resets: u64,
    /// `applied` is taken from process data out (sim backend) when any was seen.
    applied_from_pdo: bool,
    js_misses_first: Option<u64>,
    js_misses_last: u64,
    js_misses_acc: u64,
    /// The previous joint state showed new misses.
    js_missing: bool,
    js_episodes: u64,
    stages: [Option<StageEntry>; MAX_STAGES],
    /// Heartbeats of more stages than [`MAX_STAGES`].
    pub stages_dropped: u64,
}

impl Matcher {
    /// A matcher that ignores samples produced before `start_ns` (history of late joiners).
    pub fn new(start_ns: u64) -> Self {
        Self {
            start_ns,
            ring: Box::new([Slot::default(); RING]),
            started: false,
            next_final: 0,
            newest: 0,
            hops: std::array::from_fn(|_| Histogram::new()),
            end_to_end: std::array::from_fn(|_| Histogram::new()),
            tactile_age: Histogram::new(),
            topics: [TopicCounter::default(); 8],
            commands: CommandCounts::default(),
            late: 0,
            resets: 0,
            applied_from_pdo: false,
            js_misses_first: None,
            js_misses_last: 0,
            js_misses_acc: 0,
            js_missing: false,
            js_episodes: 0,
            stages: [None; MAX_STAGES],
            stages_dropped: 0,
        }
    }

    fn fresh(&self, t: u64) -> bool {
        t >= self.start_ns
    }

    /// The slot of cycle `c`, if it can still be matched.
    fn slot(&mut self, c: u64) -> Option<&mut Slot> {
        if c == 0 {
            return None;
        }
        if !self.started {
            self.started = true;
            self.next_final = c;
        }
        if c + (RING as u64) < self.next_final {
            // Far behind: the cycle numbering restarted. Flush and start over.
            self.flush(self.newest + 1);
            self.resets += 1;
            self.next_final = c;
            self.newest = c;
        } else if c < self.next_final {
            self.late += 1;
            return None;
        } else if c >= self.next_final + RING as u64 {
            if c - self.next_final > 2 * RING as u64 {
                self.flush(self.newest + 1);
                self.resets += 1;
                self.next_final = c;
            } else {
                while c >= self.next_final + RING as u64 {
                    self.finalize_next();
                }
            }
        }
        self.newest = self.newest.max(c);
        let s = &mut self.ring[(c as usize) % RING];
        if s.cycle != c {
            *s = Slot {
                cycle: c,
                ..Slot::default()
            };
        }
        Some(s)
    }

    /// A joint state (ethercat stage).
    pub fn joint_state(&mut self, js: &JointState) {
        let h = js.header;
        if !self.fresh(h.t_produced_ns) {
            return;
        }
        self.topics[TopicId::JointState as usize].see(h.seq, h.t_produced_ns);
        let missing = match self.js_misses_first {
            None => {
                self.js_misses_first = Some(js.deadline_misses);
                false
            }
            Some(_) if js.deadline_misses < self.js_misses_last => {
                // The ethercat stage restarted: keep what its earlier instance counted.
                self.js_misses_acc += self.js_misses_last;
                js.deadline_misses > 0
            }
            Some(_) => js.deadline_misses > self.js_misses_last,
        };
        // An episode: a run of joint states with new misses (one stall that overruns several
        // ticks is one episode, as it is one late sample for cyclictest).
        if missing && !self.js_missing {
            self.js_episodes += 1;
        }
        self.js_missing = missing;
        self.js_misses_last = js.deadline_misses;
        if let Some(s) = self.slot(h.cycle) {
            s.js = h.t_produced_ns;
            s.t_cycle = h.t_cycle_ns;
        }
        if js.cmd_cycle != 0
            && let Some(s) = self.slot(js.cmd_cycle)
            && s.applied_in == 0
        {
            s.applied_in = h.cycle;
            s.applied_cmd_t = js.cmd_t_produced_ns;
        }
    }

    /// Process data out (ethercat stage, sim backend).
    pub fn process_data_out(&mut self, p: &ProcessDataOut) {
        let h = p.header;
        if !self.fresh(h.t_produced_ns) {
            return;
        }
        self.topics[TopicId::ProcessDataOut as usize].see(h.seq, h.t_produced_ns);
        self.applied_from_pdo = true;
        if let Some(s) = self.slot(h.cycle) {
            s.pdo_out = h.t_produced_ns;
            if s.t_cycle == 0 {
                s.t_cycle = h.t_cycle_ns;
            }
        }
    }

    /// Process data in (sim stage).
    pub fn process_data_in(&mut self, p: &ProcessDataIn) {
        let h = p.header;
        if !self.fresh(h.t_produced_ns) {
            return;
        }
        self.topics[TopicId::ProcessDataIn as usize].see(h.seq, h.t_produced_ns);
        if let Some(s) = self.slot(h.cycle) {
            s.pdi = h.t_produced_ns;
        }
    }

    /// A tactile sample (rate and gaps only).
    pub fn tactile(&mut self, t: &TactileSample) {
        let h = t.header;
        if self.fresh(h.t_produced_ns) {
            self.topics[TopicId::Tactile as usize].see(h.seq, h.t_produced_ns);
        }
    }

    /// A contact force (filter stage).
    pub fn contact_force(&mut self, cf: &ContactForce) {
        let h = cf.header;
        if !self.fresh(h.t_produced_ns) {
            return;
        }
        self.topics[TopicId::ContactForce as usize].see(h.seq, h.t_produced_ns);
        let n = (cf.count as usize).min(cf.contacts.len());
        let src = cf.contacts[..n]
            .iter()
            .filter(|c| c.flags & Contact::VALID != 0)
            .map(|c| c.source_t_ns)
            .max()
            .unwrap_or(0);
        if let Some(s) = self.slot(h.cycle) {
            s.cf = h.t_produced_ns;
            s.cf_t_cycle = h.t_cycle_ns;
            s.tactile_src = src;
        }
    }

    /// A joint command (planner).
    pub fn joint_command(&mut self, jc: &JointCommand) {
        let h = jc.header;
        if !self.fresh(h.t_produced_ns) {
            return;
        }
        self.topics[TopicId::JointCommand as usize].see(h.seq, h.t_produced_ns);
        if let Some(s) = self.slot(h.cycle) {
            s.jc = h.t_produced_ns;
            s.jc_t_cycle = h.t_cycle_ns;
        }
    }

    /// A planner status (rate and gaps only).
    pub fn planner_status(&mut self, seq: u64, t_produced_ns: u64) {
        if self.fresh(t_produced_ns) {
            self.topics[TopicId::PlannerStatus as usize].see(seq, t_produced_ns);
        }
    }

    /// A heartbeat (every stage).
    pub fn heartbeat(&mut self, b: &Heartbeat) {
        let h = b.header;
        if !self.fresh(h.t_produced_ns) {
            return;
        }
        let tc = &mut self.topics[TopicId::Heartbeat as usize];
        tc.count += 1;
        if tc.first_t == 0 {
            tc.first_t = h.t_produced_ns;
        }
        tc.last_t = tc.last_t.max(h.t_produced_ns);
        let idx = self
            .stages
            .iter()
            .position(|e| e.as_ref().is_some_and(|e| e.name == b.stage))
            .or_else(|| self.stages.iter().position(Option::is_none));
        let Some(i) = idx else {
            self.stages_dropped += 1;
            return;
        };
        let gaps = &mut self.topics[TopicId::Heartbeat as usize].gaps;
        match &mut self.stages[i] {
            slot @ None => {
                *slot = Some(StageEntry {
                    name: b.stage,
                    pid: b.pid,
                    heartbeats: 1,
                    gaps: 0,
                    restarts: 0,
                    first: *b,
                    last: *b,
                    acc_cycles: 0,
                    acc_misses: 0,
                    worst_compute_ns: b.worst_compute_ns,
                    rss_kib: None,
                    rss_peak_kib: None,
                    rss_max_kib: None,
                });
            }
            Some(e) => {
                if b.pid != e.pid || h.seq <= e.last.header.seq {
                    e.restarts += 1;
                    e.acc_cycles += e.last.cycles.saturating_sub(e.first.cycles);
                    e.acc_misses += e
                        .last
                        .deadline_misses
                        .saturating_sub(e.first.deadline_misses);
                    e.first = Heartbeat::default();
                    e.pid = b.pid;
                } else if h.seq > e.last.header.seq + 1 {
                    let g = h.seq - e.last.header.seq - 1;
                    e.gaps += g;
                    *gaps += g;
                }
                e.heartbeats += 1;
                e.worst_compute_ns = e.worst_compute_ns.max(b.worst_compute_ns);
                e.last = *b;
            }
        }
    }

    /// Finalizes every cycle at least [`LAG`] older than the newest. Call after draining.
    pub fn advance(&mut self) {
        while self.started && self.newest >= self.next_final + LAG {
            self.finalize_next();
        }
    }

    /// Finalizes everything still pending except the last two cycles (which may be incomplete).
    pub fn finish(&mut self) {
        if self.started {
            self.flush(self.newest.saturating_sub(1));
        }
    }

    fn flush(&mut self, upto: u64) {
        while self.next_final < upto {
            self.finalize_next();
        }
    }

    fn finalize_next(&mut self) {
        let c = self.next_final;
        self.next_final += 1;
        let i = (c as usize) % RING;
        let s = self.ring[i];
        self.ring[i] = Slot::default();
        if s.cycle != c {
            return;
        }
        let d = |a: u64, b: u64| (a != 0 && b != 0).then(|| a.saturating_sub(b));
        let rec = |h: &mut Histogram, v: Option<u64>| {
            if let Some(v) = v {
                h.record(v);
            }
        };
        let t0 = if s.t_cycle != 0 {
            s.t_cycle
        } else {
            s.jc_t_cycle
        };
        // The applying exchange.
        let mut applied_t = None;
        if s.jc != 0 {
            self.commands.seen += 1;
            if s.applied_in != 0 && s.applied_cmd_t == s.jc {
                if s.applied_in == c + 1 {
                    self.commands.applied_next_cycle += 1;
                } else {
                    self.commands.applied_later += 1;
                }
                let k = s.applied_in;
                let a = self.ring[(k as usize) % RING];
                if a.cycle == k {
                    let t = if self.applied_from_pdo {
                        a.pdo_out
                    } else {
                        a.js
                    };
                    applied_t = (t != 0).then_some(t);
                }
            } else {
                self.commands.not_applied += 1;
            }
        }
        let [h0, h1, h2, h3, h4, h5] = &mut self.hops;
        rec(h0, d(s.pdo_out, s.t_cycle));
        rec(h1, d(s.pdi, s.pdo_out));
        rec(h2, d(s.js, s.pdi));
        rec(h3, d(s.cf, s.js));
        rec(h4, d(s.jc, s.cf));
        rec(h5, applied_t.and_then(|a| d(a, s.jc)));
        let [e0, e1, e2, e3] = &mut self.end_to_end;
        rec(e0, d(s.js, s.t_cycle));
        rec(e1, d(s.cf, s.cf_t_cycle));
        rec(e2, d(s.jc, s.jc_t_cycle));
        rec(e3, applied_t.and_then(|a| d(a, t0)));
        rec(&mut self.tactile_age, d(s.cf, s.tactile_src));
    }

    /// The headline histogram ([`HEADLINE`]).
    pub fn headline(&self) -> &Histogram {
        &self.end_to_end[HEADLINE_INDEX]
    }

    /// Deadline misses the joint states counted during the run.
    pub fn joint_state_misses(&self) -> u64 {
        self.js_misses_acc
            + self
                .js_misses_last
                .saturating_sub(self.js_misses_first.unwrap_or(0))
    }

    /// Whether `applied` is taken from process data out (else from the applying joint state).
    pub fn applied_from_process_data_out(&self) -> bool {
        self.applied_from_pdo
    }

    /// The stages seen, in order of first heartbeat.
    pub fn stages(&self) -> impl Iterator<Item = &StageEntry> {
        self.stages.iter().flatten()
    }

    /// The stages seen, mutable (for RSS readings).
    pub fn stages_mut(&mut self) -> impl Iterator<Item = &mut StageEntry> {
        self.stages.iter_mut().flatten()
    }
}

/// Reads `VmRSS` and `VmHWM` (KiB) of a process from `/proc/<pid>/status`.
pub fn read_rss(pid: u32) -> Option<(u64, u64)> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |key: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
    };
    Some((field("VmRSS:")?, field("VmHWM:").unwrap_or(0)))
}

impl StageEntry {
    /// Refreshes the RSS readings from `/proc` (keeps the last ones if the process is gone).
    pub fn refresh_rss(&mut self) {
        if let Some((rss, hwm)) = read_rss(self.pid) {
            self.rss_kib = Some(rss);
            self.rss_peak_kib = Some(hwm);
            self.rss_max_kib = Some(self.rss_max_kib.unwrap_or(0).max(rss));
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The report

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
    /// Key (see [`TOPICS`]).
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
            topics: TOPICS
                .iter()
                .enumerate()
                .map(|(i, n)| {
                    let t = &self.topics[i];
                    TopicStats {
                        name: n.to_string(),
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

/// Prints the report as a table.
pub fn print_table(r: &LatencyReport) {
    let f = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1}"));
    println!(
        "namespace {}: {:.1} s observed, polled every {} us; all latencies in us",
        r.namespace, r.duration_s, r.poll_us
    );
    println!(
        "{:<36} {:<9} {:>8} {:>9} {:>9} {:>9} {:>9}",
        "hop", "stage", "count", "p50", "p99", "p99.9", "max"
    );
    let row = |l: &LatencyStats, mark: &str| {
        println!(
            "{:<36} {:<9} {:>8} {:>9} {:>9} {:>9} {:>9}{mark}",
            l.name,
            l.stage.as_deref().unwrap_or(""),
            l.count,
            f(l.p50_us),
            f(l.p99_us),
            f(l.p999_us),
            f(l.max_us)
        )
    };
    for l in &r.hops {
        row(l, "");
    }
    println!("end to end (from the tick of cycle k):");
    for l in &r.end_to_end {
        row(
            l,
            if l.name == r.headline {
                "  <- headline"
            } else {
                ""
            },
        );
    }
    row(&r.tactile_age, "  (age, not a hop)");
    println!(
        "applied = the {} of the exchange that applied the command",
        r.applied_source.replace('_', " ")
    );
    println!(
        "commands: {} seen, {} applied at k+1, {} later, {} not applied",
        r.commands.seen,
        r.commands.applied_next_cycle,
        r.commands.applied_later,
        r.commands.not_applied
    );
    println!(
        "\n{:<18} {:<44} {:>8} {:>10} {:>6} {:>8}",
        "topic", "service", "count", "rate Hz", "gaps", "restarts"
    );
    for t in &r.topics {
        println!(
            "{:<18} {:<44} {:>8} {:>10} {:>6} {:>8}",
            t.name,
            t.service,
            t.count,
            f(t.rate_hz),
            t.gaps,
            t.restarts
        );
    }
    println!(
        "\n{:<12} {:>8} {:<9} {:>8} {:>7} {:>10} {:>10} {:>9} {:>9} {:>9}",
        "stage",
        "pid",
        "state",
        "cycles",
        "misses",
        "worst us",
        "restarts",
        "RSS KiB",
        "max KiB",
        "HWM KiB"
    );
    let k = |v: Option<u64>| v.map_or("-".to_string(), |v| v.to_string());
    for s in &r.stages {
        println!(
            "{:<12} {:>8} {:<9} {:>8} {:>7} {:>10.1} {:>10} {:>9} {:>9} {:>9}",
            s.name,
            s.pid,
            s.state,
            s.cycles,
            s.deadline_misses,
            s.worst_compute_us,
            s.restarts,
            k(s.rss_kib),
            k(s.rss_max_kib),
            k(s.rss_peak_kib)
        );
    }
    println!(
        "deadline misses during the run: joint state {} (in {} episodes), stages total {}; late samples {}, matching resets {}",
        r.deadline_misses.joint_state,
        r.deadline_misses.episodes,
        r.deadline_misses.stages_total,
        r.late_samples,
        r.matching_resets
    );
}

// ---------------------------------------------------------------------------------------------
// The observer

/// Options of [`observe`].
#[derive(Debug, Clone)]
pub struct ObserveOptions {
    /// Stop after this long; `None`: until SIGINT/SIGTERM.
    pub duration: Option<std::time::Duration>,
    /// How often the subscribers are drained.
    pub poll: std::time::Duration,
    /// Wait at most this long for the namespace to have a joint state service.
    pub wait_for: std::time::Duration,
    /// Print a summary line to stderr every second.
    pub progress: bool,
}

impl Default for ObserveOptions {
    fn default() -> Self {
        Self {
            duration: None,
            poll: std::time::Duration::from_micros(500),
            wait_for: std::time::Duration::from_secs(10),
            progress: true,
        }
    }
}

fn service_exists(
    name: &str,
    config: &touchplan_ipc::iceoryx2::config::Config,
) -> anyhow::Result<bool> {
    use touchplan_ipc::iceoryx2::prelude::{MessagingPattern, ServiceName};
    use touchplan_ipc::iceoryx2::service::Service as _;
    let sn = ServiceName::new(name).map_err(|e| anyhow::anyhow!("service name {name}: {e:?}"))?;
    touchplan_ipc::Service::does_exist(&sn, config, MessagingPattern::PublishSubscribe)
        .map_err(|e| anyhow::anyhow!("looking up {name}: {e:?}"))
}

/// Observes namespace `ns` as a pure subscriber and returns the report. Termination signals
/// must be blocked by the caller ([`touchplan_ipc::signals::block_termination_signals`], first
/// thing in `main`); SIGINT/SIGTERM end the observation early with a report.
pub fn observe(
    ns: &touchplan_ipc::Namespace,
    settings: &touchplan_ipc::IoxSettings,
    opts: &ObserveOptions,
) -> anyhow::Result<LatencyReport> {
    use anyhow::Context;
    use touchplan_ipc::{PeriodicTimer, Waiter, Wake, monotonic_ns, topics};

    let mut waiter = Waiter::new().context("creating the waiter")?;
    // The namespace must be live: the ethercat stage's joint state service exists. The observer
    // then opens every topic (open_or_create: a missing stage's service is created with the
    // contract's QoS and removed again with the observer's node).
    let config = settings.config().context("iceoryx2 configuration")?;
    let js_name = topics::JOINT_STATE.name(ns);
    let t_wait = std::time::Instant::now();
    while !service_exists(&js_name, &config)? {
        if t_wait.elapsed() >= opts.wait_for {
            anyhow::bail!(
                "no live pipeline in namespace {ns}: service {js_name} does not exist after {:.1} s \
                 (check --namespace, TOUCHPLAN_IOX2_ROOT and TOUCHPLAN_IOX2_PREFIX)",
                opts.wait_for.as_secs_f64()
            );
        }
        if let Wake::Terminate(_) = waiter.wait(Some(monotonic_ns() + 50_000_000))? {
            anyhow::bail!("interrupted while waiting for namespace {ns}");
        }
    }
    let node = touchplan_ipc::create_node("probe", settings).context("creating the probe node")?;
    // The largest buffer each topic's QoS allows (the Subscriber clamps).
    let big = 256;
    let js = topics::JOINT_STATE.subscriber(&node, ns, big)?;
    let pdo = topics::PROCESS_DATA_OUT.subscriber(&node, ns, big)?;
    let pdi = topics::PROCESS_DATA_IN.subscriber(&node, ns, big)?;
    let tac = topics::TACTILE.subscriber(&node, ns, big)?;
    let cf = topics::CONTACT_FORCE.subscriber(&node, ns, big)?;
    let jc = topics::JOINT_COMMAND.subscriber(&node, ns, big)?;
    let ps = topics::PLANNER_STATUS.subscriber(&node, ns, big)?;
    let hb = topics::HEARTBEAT.subscriber(&node, ns, big)?;
    let names = [
        topics::JOINT_STATE.name(ns),
        topics::PROCESS_DATA_OUT.name(ns),
        topics::PROCESS_DATA_IN.name(ns),
        topics::TACTILE.name(ns),
        topics::CONTACT_FORCE.name(ns),
        topics::JOINT_COMMAND.name(ns),
        topics::PLANNER_STATUS.name(ns),
        topics::HEARTBEAT.name(ns),
    ];

    let timer = PeriodicTimer::new(opts.poll).context("poll timer")?;
    let token = waiter.attach(&timer)?;
    let start = monotonic_ns();
    let end = opts.duration.map(|d| start + d.as_nanos() as u64);
    let mut m = Matcher::new(start);
    let mut next_report = start + 1_000_000_000;
    let mut last_counts = [0u64; 8];
    let mut last_misses = 0u64;
    loop {
        match waiter.wait(end)? {
            Wake::Terminate(_) | Wake::Deadline => break,
            Wake::Ready(r) if r.contains(token) => {
                timer.try_tick()?;
            }
            Wake::Ready(_) => {}
        }
        js.for_each(|s| m.joint_state(s))?;
        pdo.for_each(|s| m.process_data_out(s))?;
        pdi.for_each(|s| m.process_data_in(s))?;
        tac.for_each(|s| m.tactile(s))?;
        cf.for_each(|s| m.contact_force(s))?;
        jc.for_each(|s| m.joint_command(s))?;
        ps.for_each(|s| m.planner_status(s.header.seq, s.header.t_produced_ns))?;
        hb.for_each(|s| m.heartbeat(s))?;
        m.advance();
        let now = monotonic_ns();
        if now >= next_report {
            next_report += 1_000_000_000;
            for e in m.stages_mut() {
                e.refresh_rss();
            }
            if opts.progress {
                let rate = |i: usize| m.topics[i].count - last_counts[i];
                let h = m.headline();
                let misses = m.joint_state_misses();
                eprintln!(
                    "[{:>5.1} s] Hz: js {} pdo {} tactile {} cf {} jc {} | {HEADLINE} p99 {:.1} us max {:.1} us (n {}) | gaps {} | misses +{}",
                    (now - start) as f64 / 1e9,
                    rate(0),
                    rate(1),
                    rate(3),
                    rate(4),
                    rate(5),
                    h.percentile(0.99) / 1e3,
                    h.max() as f64 / 1e3,
                    h.count(),
                    m.topics.iter().map(|t| t.gaps).sum::<u64>(),
                    misses - last_misses,
                );
                last_misses = misses;
                for (i, c) in last_counts.iter_mut().enumerate() {
                    *c = m.topics[i].count;
                }
            }
        }
        if end.is_some_and(|e| now >= e) {
            break;
        }
    }
    let stop = monotonic_ns();
    m.finish();
    for e in m.stages_mut() {
        e.refresh_rss();
    }
    Ok(m.report(
        ns.as_str(),
        (stop - start) as f64 / 1e9,
        opts.poll.as_micros() as u64,
        |i| names[i].clone(),
    ))
}
