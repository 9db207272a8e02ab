//! Claims are bound to the instance (issue "correct under load"): a process of the same user
//! that publishes heartbeats with a stage's real pid (from `touchplan status`) is not that
//! stage. Two heartbeats claiming Fault for the ethercat stage must not cut power; a Fault beat
//! for the planner must not get it killed; Running beats with rising cycle counts must not hide
//! a SIGSTOPped planner: it is still found silent within its heartbeat timeout and replaced.
//! The supervisor counts the forged beats per stage (`touchplan status`).

use std::time::{Duration, Instant};
use touchplan_ipc::control::ControlClient;
use touchplan_ipc::*;
use touchplan_runtime::create_node;
use touchplan_tests::{Pipeline, until};

fn status(c: &ControlClient) -> ControlResponse {
    c.call(
        ControlRequest::new(ControlRequest::STATUS, ""),
        Duration::from_secs(2),
    )
    .expect("status")
}

fn stage<'a>(r: &'a ControlResponse, name: &str) -> &'a StageStatus {
    r.stages()
        .iter()
        .find(|s| s.stage_name() == name)
        .unwrap_or_else(|| panic!("no stage {name}"))
}

fn forged(stage: &str, pid: u32, state: StageState, cycles: u64) -> Heartbeat {
    let mut b = Heartbeat {
        pid,
        state: state as u32,
        cycles,
        error_code: 0x8130,
        ..Default::default()
    };
    write_name(&mut b.stage, stage);
    b
}

#[test]
fn forged_heartbeats_with_real_pids_are_not_acted_on() {
    let mut p = Pipeline::up("claims");
    let ns = p.sb.namespace.clone();
    let control = ControlClient::open(&p.node, &ns).expect("control");
    let forger = create_node("forger", &p.sb.settings).expect("forger node");
    let mut beats = topics::HEARTBEAT
        .publisher(&forger, &ns)
        .expect("heartbeat publisher");
    let before = status(&control);
    assert_eq!(before.energized, 1, "power is not on: {}", before.message());
    let ethercat = stage(&before, "ethercat").pid;
    let planner = stage(&before, "planner").pid;

    // 1. Fault for the ethercat stage (the critical one): power would be cut.
    for _ in 0..2 {
        beats
            .send(forged("ethercat", ethercat, StageState::Fault, 1))
            .expect("send");
        std::thread::sleep(Duration::from_millis(5));
    }
    // 2. Fault for the planner: it would be killed and restarted.
    beats
        .send(forged("planner", planner, StageState::Fault, 1))
        .expect("send");
    std::thread::sleep(Duration::from_millis(300));
    let after = status(&control);
    assert_eq!(
        after.energized,
        1,
        "forged Fault beats cut power: {}",
        after.message()
    );
    assert_eq!(
        stage(&after, "ethercat").pid,
        ethercat,
        "the ethercat stage was replaced"
    );
    assert_eq!(
        stage(&after, "planner").pid,
        planner,
        "the planner was replaced"
    );
    assert!(
        stage(&after, "ethercat").forged >= 2,
        "the forged beats were not counted"
    );
    assert!(
        stage(&after, "planner").forged >= 1,
        "the forged beat was not counted"
    );

    // 3. SIGSTOP the planner and forge Running beats with rising cycles for it: the hang must
    //    still be found within its heartbeat timeout (200 ms), not hidden for the 2.5 s we forge.
    let t_stop = Instant::now();
    // SAFETY: stopping the planner instance of our own sandbox.
    unsafe { libc::kill(planner as i32, libc::SIGSTOP) };
    let mut cycles = stage(&after, "planner").cycles;
    let mut replaced_after = None;
    while t_stop.elapsed() < Duration::from_millis(2500) {
        cycles += 5;
        beats
            .send(forged("planner", planner, StageState::Running, cycles))
            .expect("send");
        std::thread::sleep(Duration::from_millis(5));
        if replaced_after.is_none() && t_stop.elapsed().as_millis() % 50 < 5 {
            let s = status(&control);
            if stage(&s, "planner").pid != planner {
                replaced_after = Some(t_stop.elapsed());
            }
        }
    }
    let replaced_after =
        replaced_after.expect("the stopped planner was hidden by the forged beats");
    eprintln!(
        "SIGSTOPped planner replaced after {:.0} ms while forged Running beats came every 5 ms",
        replaced_after.as_secs_f64() * 1e3
    );
    // Well before the end of the forging: the forged beats did not count as its heartbeat.
    assert!(
        replaced_after < Duration::from_millis(2000),
        "found only after {replaced_after:?}"
    );
    let end = status(&control);
    assert_eq!(end.energized, 1, "power went off: {}", end.message());
    assert!(
        stage(&end, "planner").forged > 100,
        "forged Running beats not counted"
    );
    drop(beats);
    drop(forger);
    p.wait_running(&touchplan_tests::STAGES, Duration::from_secs(30));
    until(Duration::from_secs(5), || {
        (status(&control).energized == 1).then_some(())
    })
    .expect("power on at the end");
    drop(control); // its port keeps the test node's files
    eprintln!("{}", p.stop().summary());
}
