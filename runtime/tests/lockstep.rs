//! The lockstep clock's ports (touchplan_runtime::lockstep) over iceoryx2: the master's phase
//! waits complete with every participant's acknowledgement, a participant that stays silent
//! ends the wait at its bound and is named and counted, acknowledgements of another cycle or
//! phase do not count, an observer that leaves is not waited for, and a follower sees the
//! master's ticks in order.

use std::time::Duration;
use touchplan_ipc::ClockTick;
use touchplan_runtime::create_node;
use touchplan_runtime::lockstep::{Acker, Follower, LockstepConfig, Master, PhaseWait};
use touchplan_runtime::testing::Sandbox;

fn config() -> LockstepConfig {
    LockstepConfig::parse("wait_ms=40;bus=tactile;cycle=filter,planner;observers=recorder")
        .expect("config")
}

fn wait(master: &mut Master) -> PhaseWait {
    loop {
        match master.poll().expect("poll") {
            PhaseWait::Pending => std::thread::sleep(Duration::from_millis(1)),
            w => return w,
        }
    }
}

#[test]
fn phases_complete_with_every_acknowledgement_and_a_silent_stage_is_named_at_the_bound() {
    let sb = Sandbox::new("lockstep");
    let node = create_node("master", &sb.settings).expect("node");
    let ns = &sb.namespace;
    let mut master = Master::open(&node, ns, config()).expect("master");
    let mut follower = Follower::open(&node, ns).expect("follower");
    let mut tactile = Acker::open(&node, ns, "tactile").expect("acker");
    let mut filter = Acker::open(&node, ns, "filter").expect("acker");
    let mut planner = Acker::open(&node, ns, "planner").expect("acker");
    let mut recorder = Acker::open(&node, ns, "recorder").expect("acker");

    // the bus phase: the tactile stage's acknowledgement completes it
    master
        .tick(7, 1_007_000_000, 1_000_000, ClockTick::BUS)
        .expect("tick");
    master.begin(7, ClockTick::BUS, true);
    assert_eq!(master.poll().expect("poll"), PhaseWait::Pending);
    let t = follower.next_tick().expect("tick").expect("a tick");
    assert_eq!(
        (t.header.cycle, t.phase, t.header.t_cycle_ns),
        (7, ClockTick::BUS, 1_007_000_000)
    );
    tactile.ack(7, ClockTick::BUS).expect("ack");
    assert_eq!(wait(&mut master), PhaseWait::Complete);

    // the cycle phase: an acknowledgement of another cycle or phase does not count; the planner
    // stays silent and is named when the bound passes
    master.begin(7, ClockTick::CYCLE, true);
    assert!(master.deadline().is_some());
    filter.ack(6, ClockTick::CYCLE).expect("ack");
    planner.ack(7, ClockTick::BUS).expect("ack");
    filter.ack(7, ClockTick::CYCLE).expect("ack");
    let w = wait(&mut master);
    let PhaseWait::TimedOut(mask) = w else {
        panic!("{w:?}");
    };
    assert_eq!(master.missing(mask), "planner");
    let faults: Vec<_> = master.faults().collect();
    assert_eq!(
        faults,
        [
            ("tactile", 0),
            ("filter", 0),
            ("planner", 1),
            ("recorder", 0)
        ]
    );
    assert_eq!(master.total_faults(), 1);

    // the done phase without a bound (the start): an observer that leaves ends the wait, and
    // the next done phase does not wait for it
    master
        .tick(7, 1_007_000_000, 1_000_000, ClockTick::DONE)
        .expect("tick");
    master.begin(7, ClockTick::DONE, false);
    assert_eq!(master.deadline(), None);
    std::thread::sleep(Duration::from_millis(60));
    assert_eq!(master.poll().expect("poll"), PhaseWait::Pending, "no bound");
    // an observer that asks to be waited for again at cycle 9 only
    recorder.ack_until(7, ClockTick::DONE, 9).expect("ack");
    assert_eq!(wait(&mut master), PhaseWait::Complete);
    master.begin(8, ClockTick::DONE, true);
    assert_eq!(
        master.poll().expect("poll"),
        PhaseWait::Complete,
        "not waited for at 8"
    );
    master.begin(9, ClockTick::DONE, true);
    assert_eq!(
        master.poll().expect("poll"),
        PhaseWait::Pending,
        "waited for at 9"
    );
    recorder.ack(9, ClockTick::LEAVE).expect("leave");
    assert_eq!(wait(&mut master), PhaseWait::Complete);
    master.begin(10, ClockTick::DONE, true);
    assert_eq!(master.poll().expect("poll"), PhaseWait::Complete, "left");
    let t = follower.next_tick().expect("tick").expect("the done tick");
    assert_eq!((t.header.cycle, t.phase), (7, ClockTick::DONE));
    assert!(follower.next_tick().expect("tick").is_none());
}

#[test]
fn a_follower_wakes_on_the_masters_tick() {
    let sb = Sandbox::new("lockstep-wake");
    let node = create_node("master", &sb.settings).expect("node");
    let ns = &sb.namespace;
    let mut master = Master::open(&node, ns, config()).expect("master");
    let mut follower = Follower::open(&node, ns).expect("follower");
    let t0 = std::time::Instant::now();
    follower.wait(Duration::from_millis(30)).expect("wait");
    assert!(
        t0.elapsed() >= Duration::from_millis(25),
        "waited its timeout"
    );
    assert!(follower.next_tick().expect("tick").is_none());
    master
        .tick(1, 1_001_000_000, 1_000_000, ClockTick::DONE)
        .expect("tick");
    let t0 = std::time::Instant::now();
    follower.wait(Duration::from_secs(10)).expect("wait");
    assert!(t0.elapsed() < Duration::from_secs(10), "woken by the tick");
    assert_eq!(
        follower.next_tick().expect("tick").map(|t| t.header.cycle),
        Some(1)
    );
}
