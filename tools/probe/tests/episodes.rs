//! Deadline-miss episodes: a stall that costs the ethercat stage several ticks at once (timer
//! overruns) or in a row is one episode, as it is one late sample for cyclictest.

use touchplan_ipc::JointState;
use touchplan_probe::latency::Matcher;

fn js(seq: u64, misses: u64) -> JointState {
    let mut js = JointState {
        deadline_misses: misses,
        ..Default::default()
    };
    js.header.seq = seq;
    js.header.cycle = seq;
    js.header.t_cycle_ns = 1_000 + seq * 1_000_000;
    js.header.t_produced_ns = js.header.t_cycle_ns + 50_000;
    js
}

#[test]
fn runs_of_misses_count_once() {
    let mut m = Matcher::new(0);
    // misses per joint state: 0 0 | +5 (one overrun of 5 ticks) | 0 0 | +1 +1 +1 | 0 | +2 | 0
    let deltas = [0, 0, 5, 0, 0, 1, 1, 1, 0, 2, 0];
    let mut total = 7; // a count from before the probe started
    for (i, d) in deltas.iter().enumerate() {
        total += d;
        m.joint_state(&js(i as u64 + 1, total));
    }
    let r = m.report("t", 1.0, 100, |_| String::new());
    assert_eq!(r.deadline_misses.joint_state, 10);
    assert_eq!(r.deadline_misses.episodes, 3);
}
