//! The whole pipeline under the supervisor on the lockstep clock (`[clock] mode = "lockstep"`),
//! beside a CPU load on every core (`stress-ng` if installed): the planner killed (SIGKILL) and
//! the filter stopped (SIGSTOP) during the run. The cycle master ends each of their phase waits
//! at its bound and goes on, the supervisor promotes their standbys, the clock keeps ticking
//! with commands applied every cycle again, power stays on throughout and no invalid output
//! reaches a drive (the simulator's drive guard, no NaN).

use std::time::{Duration, Instant};
use touchplan_ipc::{JointState, topics};
use touchplan_tests::{Pipeline, STAGES, Sandbox, alive, shipped_launch, until};

fn lockstep_launch(sb: &Sandbox) -> std::path::PathBuf {
    let text = shipped_launch("config/launch/sim.toml") + "\n[clock]\nmode = \"lockstep\"\n";
    let path = sb.dir.join("lockstep.toml");
    std::fs::create_dir_all(&sb.dir).expect("sandbox dir");
    std::fs::write(&path, text).expect("write launch");
    path
}

/// The newest joint state's cycle, once one newer than `after` came.
fn cycle_after(js: &touchplan_ipc::Subscriber<JointState>, after: u64, timeout: Duration) -> u64 {
    until(timeout, || {
        js.latest()
            .expect("rx")
            .map(|s| s.header.cycle)
            .filter(|&c| c > after)
    })
    .unwrap_or_else(|| panic!("the lockstep clock stands still after cycle {after}"))
}

/// Commands applied in consecutive cycles again (the planner's outputs of k-1 at k).
fn commands_flow(js: &touchplan_ipc::Subscriber<JointState>, what: &str) -> u64 {
    until(Duration::from_secs(20), || {
        js.latest()
            .expect("rx")
            .filter(|s| s.flags & JointState::HOLDING == 0 && s.cmd_cycle + 1 == s.header.cycle)
    })
    .unwrap_or_else(|| panic!("commands did not return after {what}"))
    .header
    .cycle
}

#[test]
fn a_killed_and_a_stopped_stage_in_lockstep_are_replaced_and_the_clock_goes_on() {
    // stopped with its workers when the test ends, panics included (a load left running
    // would slow the tests after this one)
    let load = touchplan_tests::failover::Load::start(120);
    eprintln!(
        "load: {}",
        if load.is_some() {
            "stress-ng --cpu 0"
        } else {
            "none (no stress-ng)"
        }
    );
    let sb = Sandbox::new("lockstep");
    let launch = lockstep_launch(&sb);
    let mut p = Pipeline::launch(sb, &launch, &STAGES);
    assert!(
        p.wait_relay(0, true, Duration::from_secs(20)).is_some(),
        "power never came on"
    );
    let js = topics::JOINT_STATE
        .subscriber(&p.node, &p.sb.namespace, 16)
        .expect("joint states");
    let t0 = Instant::now();
    let c0 = commands_flow(&js, "the start");
    let c1 = cycle_after(&js, c0 + 1000, Duration::from_secs(30));
    let rate = (c1 - c0) as f64 / t0.elapsed().as_secs_f64();

    // the planner killed: its phase waits end at their bound, its standby takes over
    let planner = p.pid("planner");
    // SAFETY: signalling a child process of the test.
    unsafe { libc::kill(planner as i32, libc::SIGKILL) };
    let t = Instant::now();
    let new_planner = until(Duration::from_secs(20), || {
        p.wait_running(&STAGES, Duration::from_secs(20));
        Some(p.pid("planner")).filter(|&pid| pid != planner)
    })
    .expect("the killed planner was not replaced");
    let at = commands_flow(&js, "the planner's kill");
    let planner_back = t.elapsed();

    // the filter stopped alive: silent, killed at its heartbeat timeout, replaced
    let filter = p.pid("filter");
    // SAFETY: as above.
    unsafe { libc::kill(filter as i32, libc::SIGSTOP) };
    let t = Instant::now();
    // Silent for the supervisor's heartbeat timeout (200 ms), longer than a phase's bound
    // (150 ms): the data say so, a joint state flags the cycle whose wait ended at its bound.
    // (A killed stage's warm standby may answer within the bound: then no cycle is late.)
    let late = until(Duration::from_secs(20), || {
        let mut seen = None;
        js.for_each(|s| {
            if s.flags & JointState::LOCKSTEP_LATE != 0 {
                seen = Some(s.header.cycle);
            }
        })
        .expect("rx");
        seen
    })
    .expect("no joint state flagged lockstep_late while the filter was stopped");
    let new_filter = until(Duration::from_secs(20), || {
        p.wait_running(&STAGES, Duration::from_secs(20));
        Some(p.pid("filter")).filter(|&pid| pid != filter)
    })
    .expect("the stopped filter was not replaced");
    let filter_back = t.elapsed();
    assert!(
        until(Duration::from_secs(5), || (!alive(filter)).then_some(())).is_some(),
        "the stopped filter was left alive"
    );
    let contact = topics::CONTACT_FORCE
        .subscriber(&p.node, &p.sb.namespace, 16)
        .expect("contact forces");
    let cf = until(Duration::from_secs(20), || contact.latest().expect("rx"))
        .expect("no contact force from the new filter");
    let end = cycle_after(&js, cf.header.cycle + 500, Duration::from_secs(30));
    eprintln!(
        "lockstep beside the load: {rate:.0} cycles/s; planner killed at cycle ~{c1}, standby \
         (pid {new_planner}) applying commands again at cycle {at} after {planner_back:?}; \
         filter stopped, cycle {late} flagged lockstep_late, replaced (pid {new_filter}) after \
         {filter_back:?}; clock at cycle {end}"
    );
    drop((js, contact));
    let inv = p.invariants();
    let on = inv.relay_change_after(0, true).expect("power on").0;
    assert!(
        inv.relay_change_after(on, false).is_none(),
        "power was cut: {:?}",
        inv.relay
    );
    let inv = p.stop();
    eprintln!("{}", inv.summary());
    drop(load);
}
