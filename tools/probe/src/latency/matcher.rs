//! Matching the samples of each 1 kHz cycle and counting every topic: no allocation after
//! [`Matcher::new`].

use super::{HEADLINE_INDEX, LAG, MAX_STAGES, RING};
use crate::hist::Histogram;
use serde::Serialize;
use touchplan_ipc::registry::{self, TOPIC_COUNT};
use touchplan_ipc::{
    Contact, ContactForce, Header, Heartbeat, JointCommand, JointState, PlannerStatus,
    ProcessDataIn, ProcessDataOut, STAGE_NAME_LEN, TactileSample, read_name, topics,
};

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

/// The registry positions of the topics the matching reads.
#[derive(Debug, Clone, Copy)]
struct Indices {
    joint_state: usize,
    process_data_out: usize,
    process_data_in: usize,
    tactile: usize,
    contact_force: usize,
    joint_command: usize,
    planner_status: usize,
    heartbeat: usize,
}

impl Indices {
    fn new() -> Self {
        fn at<T: touchplan_ipc::Contract>(t: &touchplan_ipc::Topic<T>) -> usize {
            registry::info(t).map_or(usize::MAX, |i| i.index())
        }
        Self {
            joint_state: at(&topics::JOINT_STATE),
            process_data_out: at(&topics::PROCESS_DATA_OUT),
            process_data_in: at(&topics::PROCESS_DATA_IN),
            tactile: at(&topics::TACTILE),
            contact_force: at(&topics::CONTACT_FORCE),
            joint_command: at(&topics::JOINT_COMMAND),
            planner_status: at(&topics::PLANNER_STATUS),
            heartbeat: at(&topics::HEARTBEAT),
        }
    }
}

/// Matches the samples of each cycle and accumulates every statistic. Allocates only in
/// [`Matcher::new`].
pub struct Matcher {
    idx: Indices,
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
    /// Age of the contact force the planner stepped with: its planner status's publication
    /// minus the contact force's (ns). The filter computes in parallel (issue 20): the planner
    /// uses the newest force, usually that of the cycle before.
    pub force_age: Histogram,
    /// Planner steps by how many cycles their contact force was behind the joint state: 0, 1,
    /// 2, 3 or more, and without a force (stale).
    pub force_lag: [u64; 5],
    /// Per registry topic ([`registry::TOPICS`] order).
    pub topics: [TopicCounter; TOPIC_COUNT],
    /// Joint-command outcomes.
    pub commands: CommandCounts,
    /// Samples for a cycle that was already finalized.
    pub late: u64,
    /// The cycle numbering jumped (ethercat restarted or a long stall): matching restarted.
    pub resets: u64,
    /// `applied` is taken from process data out (sim backend) when any was seen.
    pub(super) applied_from_pdo: bool,
    js_misses_first: Option<u64>,
    js_misses_last: u64,
    js_misses_acc: u64,
    /// The previous joint state showed new misses.
    js_missing: bool,
    pub(super) js_episodes: u64,
    stages: [Option<StageEntry>; MAX_STAGES],
    /// Heartbeats of more stages than [`MAX_STAGES`].
    pub stages_dropped: u64,
}

impl Matcher {
    /// A matcher that ignores samples produced before `start_ns` (history of late joiners).
    pub fn new(start_ns: u64) -> Self {
        Self {
            idx: Indices::new(),
            start_ns,
            ring: Box::new([Slot::default(); RING]),
            started: false,
            next_final: 0,
            newest: 0,
            hops: std::array::from_fn(|_| Histogram::new()),
            end_to_end: std::array::from_fn(|_| Histogram::new()),
            tactile_age: Histogram::new(),
            force_age: Histogram::new(),
            force_lag: [0; 5],
            topics: [TopicCounter::default(); TOPIC_COUNT],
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
        self.topics[self.idx.joint_state].see(h.seq, h.t_produced_ns);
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
        self.topics[self.idx.process_data_out].see(h.seq, h.t_produced_ns);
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
        self.topics[self.idx.process_data_in].see(h.seq, h.t_produced_ns);
        if let Some(s) = self.slot(h.cycle) {
            s.pdi = h.t_produced_ns;
        }
    }

    /// A tactile sample (rate and gaps only).
    pub fn tactile(&mut self, t: &TactileSample) {
        let h = t.header;
        if self.fresh(h.t_produced_ns) {
            self.topics[self.idx.tactile].see(h.seq, h.t_produced_ns);
        }
    }

    /// A contact force (filter stage).
    pub fn contact_force(&mut self, cf: &ContactForce) {
        let h = cf.header;
        if !self.fresh(h.t_produced_ns) {
            return;
        }
        self.topics[self.idx.contact_force].see(h.seq, h.t_produced_ns);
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
        self.topics[self.idx.joint_command].see(h.seq, h.t_produced_ns);
        if let Some(s) = self.slot(h.cycle) {
            s.jc = h.t_produced_ns;
            s.jc_t_cycle = h.t_cycle_ns;
        }
    }

    /// A planner status: the age and lag of the contact force its step used.
    pub fn planner_status(&mut self, ps: &PlannerStatus) {
        let h = ps.header;
        if !self.fresh(h.t_produced_ns) {
            return;
        }
        self.topics[self.idx.planner_status].see(h.seq, h.t_produced_ns);
        if ps.flags & PlannerStatus::CONTACT_STALE != 0 || ps.contact_cycle == 0 {
            self.force_lag[4] += 1;
            return;
        }
        let lag = h.cycle.saturating_sub(ps.contact_cycle);
        self.force_lag[(lag as usize).min(3)] += 1;
        let c = ps.contact_cycle;
        let s = self.ring[(c as usize) % RING];
        if s.cycle == c && s.cf != 0 {
            self.force_age.record(h.t_produced_ns.saturating_sub(s.cf));
        }
    }

    /// A sample of the registry topic at `index`: matched if the matching reads its topic,
    /// counted otherwise.
    pub fn sample(&mut self, index: usize, s: &registry::RawSample) {
        fn typed<T: touchplan_ipc::Contract>(
            m: &mut Matcher,
            s: &registry::RawSample,
            f: fn(&mut Matcher, &T),
        ) {
            if let Some(v) = s.get::<T>() {
                f(m, &v);
            }
        }
        let i = self.idx;
        type Handler = fn(&mut Matcher, &registry::RawSample);
        let matched: [(usize, Handler); 8] = [
            (i.joint_state, |m, s| typed(m, s, Matcher::joint_state)),
            (i.process_data_out, |m, s| {
                typed(m, s, Matcher::process_data_out)
            }),
            (i.process_data_in, |m, s| {
                typed(m, s, Matcher::process_data_in)
            }),
            (i.tactile, |m, s| typed(m, s, Matcher::tactile)),
            (i.contact_force, |m, s| typed(m, s, Matcher::contact_force)),
            (i.joint_command, |m, s| typed(m, s, Matcher::joint_command)),
            (i.planner_status, |m, s| {
                typed(m, s, Matcher::planner_status)
            }),
            (i.heartbeat, |m, s| typed(m, s, Matcher::heartbeat)),
        ];
        match matched.iter().find(|(k, _)| *k == index) {
            Some((_, f)) => f(self, s),
            None => self.other(index, &s.header()),
        }
    }

    /// A sample of any other topic (rate, gaps and restarts only); `index` is its registry
    /// position.
    pub fn other(&mut self, index: usize, h: &Header) {
        if self.fresh(h.t_produced_ns)
            && let Some(c) = self.topics.get_mut(index)
        {
            c.see(h.seq, h.t_produced_ns);
        }
    }

    /// The registry position of the topic a counter in [`Matcher::topics`] belongs to, for
    /// the topics the matching reads: joint state, process data out and in, tactile, contact
    /// force, joint command (in that order).
    pub fn pipeline_topics(&self) -> [usize; 6] {
        let i = self.idx;
        [
            i.joint_state,
            i.process_data_out,
            i.process_data_in,
            i.tactile,
            i.contact_force,
            i.joint_command,
        ]
    }

    /// A heartbeat (every stage).
    pub fn heartbeat(&mut self, b: &Heartbeat) {
        let h = b.header;
        if !self.fresh(h.t_produced_ns) {
            return;
        }
        let tc = &mut self.topics[self.idx.heartbeat];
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
        let gaps = &mut self.topics[self.idx.heartbeat].gaps;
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
        rec(h4, d(s.jc, s.js));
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
