//! The observer's matching allocates nothing per sample: feeding a [`Matcher`] the samples of
//! many cycles (in stage order and shuffled within a cycle, with losses, late samples and a
//! cycle-number restart) after its creation makes no allocation request at all.

use touchplan_ipc::*;
use touchplan_probe::latency::Matcher;
use touchplan_runtime::alloc::CyclicAlloc;

#[global_allocator]
static ALLOC: CyclicAlloc = CyclicAlloc;

struct Feed {
    seq: u64,
}

impl Feed {
    fn cycle(&mut self, m: &mut Matcher, k: u64, t0: u64, drop_pdo: bool) {
        self.seq += 1;
        let seq = self.seq;
        let h = |dt: u64| Header {
            seq,
            cycle: k,
            t_cycle_ns: t0,
            t_produced_ns: t0 + dt,
        };
        let pdo = ProcessDataOut {
            header: h(20_000),
            ..Default::default()
        };
        let pdi = ProcessDataIn {
            header: h(60_000),
            ..Default::default()
        };
        let js = JointState {
            header: h(80_000),
            cmd_cycle: k - 1,
            cmd_t_produced_ns: t0 - 1_000_000 + 200_000,
            deadline_misses: k / 100,
            ..Default::default()
        };
        let mut cf = ContactForce {
            header: h(120_000),
            count: 1,
            ..Default::default()
        };
        cf.contacts[0].flags = Contact::VALID;
        cf.contacts[0].source_t_ns = t0 - 2_000_000;
        let jc = JointCommand {
            header: h(200_000),
            ..Default::default()
        };
        let mut hb = Heartbeat {
            header: h(10_000),
            pid: 42 + (k % 2) as u32,
            cycles: k,
            ..Default::default()
        };
        write_name(
            &mut hb.stage,
            if k.is_multiple_of(2) {
                "ethercat"
            } else {
                "planner"
            },
        );
        // Out of stage order on purpose: the observer drains topics one after the other.
        m.joint_command(&jc);
        m.joint_state(&js);
        if !drop_pdo {
            m.process_data_out(&pdo);
        }
        m.contact_force(&cf);
        m.process_data_in(&pdi);
        m.heartbeat(&hb);
        // the planner stepped with the contact force of the cycle before (the filter runs in
        // parallel), every 50th cycle without one
        let mut ps = PlannerStatus {
            header: h(210_000),
            contact_cycle: k - 1,
            ..Default::default()
        };
        if k.is_multiple_of(50) {
            ps.flags = PlannerStatus::CONTACT_STALE;
            ps.contact_cycle = 0;
        }
        m.planner_status(&ps);
        m.advance();
    }
}

#[test]
fn matching_allocates_nothing_per_sample() {
    let t_start = 1_000_000_000_000u64;
    let mut m = Matcher::new(t_start);
    let mut f = Feed { seq: 0 };
    // Warm-up (nothing should allocate even here, but the claim is about steady state).
    for k in 1..=100u64 {
        f.cycle(&mut m, k, t_start + k * 1_000_000, false);
    }
    let before = CyclicAlloc::thread_allocations();
    for k in 101..=20_000u64 {
        f.cycle(&mut m, k, t_start + k * 1_000_000, k % 97 == 0);
    }
    // A late sample of a finalized cycle, then the cycle numbers restart (ethercat restarted).
    let mut late = JointCommand::default();
    late.header.cycle = 20_000 - 300;
    late.header.t_produced_ns = t_start + 1;
    m.joint_command(&late);
    for k in 1..=500u64 {
        f.cycle(&mut m, k, t_start + (30_000 + k) * 1_000_000, false);
    }
    m.finish();
    let after = CyclicAlloc::thread_allocations();
    assert_eq!(after - before, 0, "allocations while matching");

    // And the matching is right: every hop and latency as fed.
    assert!(m.late >= 1);
    assert_eq!(m.resets, 1);
    let hop = |i: usize| &m.hops[i];
    let p50 = |h: &touchplan_probe::hist::Histogram| h.percentile(0.5);
    assert!((p50(hop(0)) - 20_000.0).abs() < 200.0);
    assert!((p50(hop(1)) - 40_000.0).abs() < 400.0);
    assert!((p50(hop(2)) - 20_000.0).abs() < 200.0);
    assert!((p50(hop(3)) - 40_000.0).abs() < 400.0);
    // the planner's hop from the joint state (it does not wait for the contact force)
    assert!((p50(hop(4)) - 120_000.0).abs() < 1_200.0);
    // Applied at the next tick's process data out: 1 ms + 20 us - 200 us.
    assert!((p50(hop(5)) - 820_000.0).abs() < 8_000.0);
    assert!((p50(m.headline()) - 200_000.0).abs() < 2_000.0);
    assert!((p50(&m.tactile_age) - 2_120_000.0).abs() < 20_000.0);
    // the force the planner used: the cycle before's, 1 ms - 120 us + 210 us old
    assert!((p50(&m.force_age) - 1_090_000.0).abs() < 11_000.0);
    let [l0, l1, l2, l3, stale] = m.force_lag;
    assert_eq!((l0, l2, l3), (0, 0, 0));
    assert!(
        l1 > 19_000 && stale > 390 && stale < 420,
        "{:?}",
        m.force_lag
    );
    // Process data out dropped every 97th cycle: those hops are unmatched, the rest count.
    assert!(hop(0).count() > 20_000 && hop(0).count() < 20_500);
    assert!(m.commands.applied_next_cycle > 20_000);
    assert_eq!(m.commands.applied_later, 0);
    assert_eq!(m.stages().count(), 2);
}
