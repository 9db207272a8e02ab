//! A lost event wake-up must not stall a stage.
//!
//! The event of iceoryx2 0.10 (`UnixDatagramShmCountingBitSet`) is a bit set in shared memory
//! plus one datagram per wake-up, with a state IDLE -> PENDING -> NOTIFIED. A notifier that finds
//! the state NOTIFIED sets its bit and sends no datagram. The listener's `try_wait` first swaps
//! NOTIFIED -> IDLE, then empties its socket and drains the bits. If a whole notification (bit,
//! datagram, NOTIFIED) falls between the listener's swap and its emptying of the socket, the
//! listener reads that datagram and bit and leaves the state NOTIFIED with an empty socket:
//! later notifications send nothing, and a listener that only waits on its socket sleeps until
//! something else makes it call `try_wait`. (Read from iceoryx2-cal 0.10 `event/common.rs`; the
//! window is a few instructions wide unless the listener is preempted inside it, and this
//! machine did not hit it in 450,000 wake-ups under stress-ng.)
//!
//! touchplan's stages therefore do not rely on every wake-up arriving: [`Stage::wait`] returns
//! at every heartbeat tick as well, and every stage drains its listeners and looks at its inputs
//! at every wake. A lost wake-up then costs at most one heartbeat period. This test checks the
//! mechanism: with a listener that never fires, the wait still returns at the heartbeat rate.

use std::time::{Duration, Instant};
use touchplan_ipc::EventTopic;
use touchplan_runtime::testing::Sandbox;
use touchplan_runtime::{Stage, Wake};

const EVENT: EventTopic = EventTopic {
    suffix: "test/lost_wakeup",
    max_notifiers: 1,
    max_listeners: 1,
};

#[test]
fn the_wait_returns_at_every_heartbeat_tick_so_listeners_are_drained() {
    let sb = Sandbox::new("lostwake");
    let mut stage = Stage::builder("lostwake")
        .namespace(sb.namespace.clone())
        .iox_settings(sb.settings.clone())
        .heartbeat_period(Duration::from_millis(5))
        .create()
        .expect("stage");
    let listener = EVENT
        .listener(stage.node(), &sb.namespace)
        .expect("listener");
    let notifier = EVENT
        .notifier(stage.node(), &sb.namespace)
        .expect("notifier");
    let token = stage.attach(&listener).expect("attach");
    // No event: the wait returns anyway, at the heartbeat ticks (about 40 in 200 ms).
    let t0 = Instant::now();
    let mut wakes = 0;
    while t0.elapsed() < Duration::from_millis(200) {
        match stage.wait(None).expect("wait") {
            Wake::Ready(r) => {
                assert!(!r.contains(token), "a listener without events was ready");
                wakes += 1;
            }
            w => panic!("unexpected {w:?}"),
        }
    }
    eprintln!("{wakes} returns in 200 ms without any event (heartbeat period 5 ms)");
    assert!(
        wakes >= 10,
        "the wait returned only {wakes} times in 200 ms"
    );
    // A pending event is drained at the next wake, whichever source woke the stage.
    notifier.notify().expect("notify");
    let mut found = 0;
    let t1 = Instant::now();
    while found == 0 && t1.elapsed() < Duration::from_secs(1) {
        if let Wake::Ready(_) = stage.wait(None).expect("wait") {
            found = listener.try_wait(|_| {}).expect("drain");
        }
    }
    assert!(found > 0, "the pending event was never drained");
    stage.shutdown();
}
