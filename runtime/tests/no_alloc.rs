//! After warm-up, 10,000 cycles of publish + notify + wait + receive + heartbeat allocate
//! nothing: no call reaches the system allocator. (iceoryx2 0.10's per-loan `Rc` is recycled by
//! [`touchplan_runtime::alloc::CyclicAlloc`], the allocator every stage binary uses; the test
//! reports how many such loans it served.)

use touchplan_ipc::*;
use touchplan_runtime::alloc::CyclicAlloc;
use touchplan_runtime::testing::Sandbox;
use touchplan_runtime::*;

#[global_allocator]
static GLOBAL: CyclicAlloc = CyclicAlloc;

#[test]
fn the_cyclic_path_allocates_nothing() {
    let sb = Sandbox::new("alloc");
    let mut stage = Stage::builder("alloc-test")
        .namespace(sb.namespace.clone())
        .iox_settings(sb.settings.clone())
        .create()
        .expect("stage");
    let mut state_pub = topics::JOINT_STATE
        .publisher(stage.node(), &sb.namespace)
        .expect("pub");
    let state_sub = topics::JOINT_STATE
        .subscriber(stage.node(), &sb.namespace, 4)
        .expect("sub");
    let notifier = topics::CYCLE
        .notifier(stage.node(), &sb.namespace)
        .expect("notifier");
    let listener = topics::CYCLE
        .listener(stage.node(), &sb.namespace)
        .expect("listener");
    let token = stage.attach(&listener).expect("attach");

    let mut received = 0u64;
    let mut cycle = |stage: &mut Stage, k: u64| {
        let started = stage.begin_cycle();
        let mut s = JointState::default();
        s.header.cycle = k;
        s.count = 9;
        s.position[3] = k as f64;
        state_pub.send(s).expect("send");
        notifier.notify().expect("notify");
        match stage.wait(Some(monotonic_ns() + 50_000_000)).expect("wait") {
            Wake::Ready(r) if r.contains(token) => {
                listener.try_wait(|_| {}).expect("drain");
            }
            other => panic!("unexpected wake {other:?}"),
        }
        let got = state_sub.latest().expect("rx").expect("a sample");
        assert_eq!(got.header.cycle, k);
        assert_eq!(got.position[3], k as f64);
        received += 1;
        stage.end_cycle(started, k, false);
        stage.send_heartbeat().expect("heartbeat");
    };
    for k in 0..1_000 {
        cycle(&mut stage, k);
    }
    let sys0 = CyclicAlloc::thread_system_allocations();
    let rec0 = CyclicAlloc::recycled_allocations();
    for k in 1_000..11_000 {
        cycle(&mut stage, k);
    }
    let sys = CyclicAlloc::thread_system_allocations() - sys0;
    let rec = CyclicAlloc::recycled_allocations() - rec0;
    eprintln!("10,000 cycles: {sys} system allocations, {rec} iceoryx2 loan blocks recycled");
    assert_eq!(received, 11_000);
    assert_eq!(
        sys, 0,
        "{sys} allocations reached the system allocator in 10,000 cycles"
    );
    // Two sends per cycle (joint state, heartbeat) plus the timed heartbeats inside the wait:
    // their loans were recycled, which shows the counter sees the cycle's allocations at all.
    assert!(rec >= 20_000, "only {rec} loans seen");
}

#[test]
fn the_strict_counter_sees_every_request_of_this_thread() {
    let before = CyclicAlloc::thread_allocations();
    let v: Vec<u8> = Vec::with_capacity(16); // small: recycled, but still a request
    let w: Vec<u8> = Vec::with_capacity(4096); // large: reaches the system allocator
    assert_eq!(CyclicAlloc::thread_allocations() - before, 2);
    drop((v, w));
}
