//! What the bridge tests measure of the loop beside the bridge: the cycle's rate and period,
//! the stages' deadline misses and the critical path's end-to-end time (cycle start -> joint
//! command), over one phase; and the bridge's own counters.

use std::time::{Duration, Instant};
use touchplan_ipc::*;

/// The pipeline's figures over one phase, from every joint state (the 1 kHz cycle) and every
/// joint command.
#[derive(Debug, Clone, Copy)]
pub struct Figures {
    /// Joint states the loop published (by their sequence numbers, whether or not the test
    /// read every one).
    pub samples: u64,
    /// Their span by their own stamps (s).
    pub seconds: f64,
    /// Period between consecutive joint states, p50 (us).
    pub p50_us: f64,
    /// ... p99 (us).
    pub p99_us: f64,
    /// Deadline misses the ethercat stage counted meanwhile.
    pub misses: u64,
    /// Cycle start -> joint command of that cycle (`t_produced_ns - t_cycle_ns`), p50 (us).
    pub e2e_p50_us: f64,
    /// ... p99 (us).
    pub e2e_p99_us: f64,
}

impl Figures {
    /// Joint states per second.
    pub fn rate(&self) -> f64 {
        self.samples as f64 / self.seconds
    }
}

impl std::fmt::Display for Figures {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:.1} Hz, period p50 {:.1} us p99 {:.1} us, {} deadline misses in {:.1} s, \
             cycle start -> joint command p50 {:.1} us p99 {:.1} us",
            self.rate(),
            self.p50_us,
            self.p99_us,
            self.misses,
            self.seconds,
            self.e2e_p50_us,
            self.e2e_p99_us
        )
    }
}

/// The `q` quantile of `sorted` (ns), in us.
pub fn percentile(sorted: &[u64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i] as f64 / 1e3
}

/// Reads every joint state and joint command for `d`.
pub fn measure(
    js: &Subscriber<JointState>,
    cmds: &Subscriber<JointCommand>,
    d: Duration,
) -> Figures {
    let mut last: Option<(u64, u64)> = None;
    let mut first: Option<(u64, u64)> = None;
    let mut periods = Vec::with_capacity(8192);
    let mut e2e = Vec::with_capacity(8192);
    let mut misses = (None::<u64>, 0u64);
    js.for_each(|_| {}).expect("drain");
    cmds.for_each(|_| {}).expect("drain");
    let t0 = Instant::now();
    while t0.elapsed() < d {
        js.for_each(|s| {
            if let Some((seq, t)) = last
                && s.header.seq == seq + 1
            {
                periods.push(s.header.t_produced_ns.saturating_sub(t));
            }
            last = Some((s.header.seq, s.header.t_produced_ns));
            first.get_or_insert((s.header.seq, s.header.t_produced_ns));
            misses.0.get_or_insert(s.deadline_misses);
            misses.1 = s.deadline_misses;
        })
        .expect("rx");
        cmds.for_each(|c| {
            if c.header.t_cycle_ns > 0 {
                e2e.push(c.header.t_produced_ns.saturating_sub(c.header.t_cycle_ns));
            }
        })
        .expect("rx");
        std::thread::sleep(Duration::from_millis(1));
    }
    let ((s0, t0), (s1, t1)) = (first.expect("a joint state"), last.expect("a joint state"));
    periods.sort_unstable();
    e2e.sort_unstable();
    assert!(
        periods.len() > 100,
        "too few joint states: {}",
        periods.len()
    );
    Figures {
        samples: s1 - s0,
        seconds: t1.saturating_sub(t0) as f64 / 1e9,
        p50_us: percentile(&periods, 0.5),
        p99_us: percentile(&periods, 0.99),
        misses: misses.1 - misses.0.unwrap_or(misses.1),
        e2e_p50_us: percentile(&e2e, 0.5),
        e2e_p99_us: percentile(&e2e, 0.99),
    }
}

/// A free TCP port on `addr`.
pub fn free_port_on(addr: &str) -> u16 {
    std::net::TcpListener::bind((addr, 0))
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

/// A free TCP port on localhost.
pub fn free_port() -> u16 {
    free_port_on("127.0.0.1")
}

/// The bridge's newest `bridge/status`.
pub fn bridge_status(node: &IoxNode, ns: &Namespace) -> Option<BridgeStatus> {
    let sub = topics::BRIDGE_STATUS.subscriber(node, ns, 4).ok()?;
    crate::until(Duration::from_secs(2), || sub.latest().ok().flatten())
}
