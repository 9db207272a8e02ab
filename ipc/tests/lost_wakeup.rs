//! iceoryx2 0.10 can lose an event wake-up for good, and touchplan's stages survive it.
//!
//! The event of iceoryx2 0.10 (`UnixDatagramShmCountingBitSet`) is a bit set in shared memory
//! plus one datagram per wake-up, with a state IDLE -> PENDING -> NOTIFIED. A notifier that finds
//! the state NOTIFIED sets its bit and sends no datagram (the listener will drain the bits
//! anyway). The listener's `try_wait` first swaps NOTIFIED -> IDLE, then empties the socket and
//! drains the bits. If a notification comes between the listener's swap and its emptying of the
//! socket, the notifier sends a datagram and sets NOTIFIED again; the listener then reads that
//! datagram and the bit, and the state is left NOTIFIED with an empty socket: every later
//! notification finds NOTIFIED, sends nothing, and a listener that waits on the socket (epoll)
//! sleeps forever. Only another `try_wait` (for any other reason) clears it.
//!
//! This is the filter stage's silent stall under load (it beat Running, from its heartbeat timer,
//! and processed nothing until its stall timeout restarted it) and the simulator's (no answer to
//! the ethercat stage: a bus fault). The stages therefore drain their listeners on every wake,
//! and [`touchplan_ipc::Stage::wait`] returns on every heartbeat tick (5 ms): a lost wake-up
//! costs at most one heartbeat period.
//!
//! `the_race_happens_and_a_periodic_drain_recovers` hammers one event from a notifier thread
//! while a listener thread waits on its file descriptor (with a 20 ms timeout standing in for the
//! heartbeat tick): it counts the waits that timed out although notifications kept coming (lost
//! wake-ups) and checks that every one of them was recovered by the drain after the timeout, i.e.
//! that the listener never stops receiving.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};
use touchplan_ipc::testing::Sandbox;
use touchplan_ipc::{EventTopic, Namespace, Waiter, Wake, create_node};

const EVENT: EventTopic = EventTopic {
    suffix: "test/lost_wakeup",
    max_notifiers: 1,
    max_listeners: 1,
};

#[test]
fn the_race_happens_and_a_periodic_drain_recovers() {
    let sb = Sandbox::new("lostwake");
    let ns = Namespace::new(&sb.namespace.to_string()).expect("ns");
    let settings = sb.settings.clone();
    let stop = Arc::new(AtomicBool::new(false));
    let sent = Arc::new(AtomicU64::new(0));
    let ready = Arc::new(AtomicBool::new(false));
    let notifier = {
        let (stop, sent, ready, ns, settings) =
            (stop.clone(), sent.clone(), ready.clone(), ns.clone(), settings.clone());
        std::thread::spawn(move || {
            let node = create_node("notifier", &settings).expect("node");
            let n = EVENT.notifier(&node, &ns).expect("notifier");
            while !ready.load(Ordering::Acquire) {
                std::thread::sleep(Duration::from_millis(1));
            }
            while !stop.load(Ordering::Relaxed) {
                let _ = n.notify();
                sent.fetch_add(1, Ordering::Relaxed);
                // Bursts with short pauses: both sides keep hitting the window.
                if sent.load(Ordering::Relaxed) % 64 == 0 {
                    std::thread::sleep(Duration::from_micros(50));
                }
            }
        })
    };
    let node = create_node("listener", &settings).expect("node");
    let listener = EVENT.listener(&node, &ns).expect("listener");
    let mut waiter = Waiter::without_signals().expect("waiter");
    let token = waiter.attach(&listener).expect("attach");
    ready.store(true, Ordering::Release);
    let t0 = Instant::now();
    let (mut lost, mut recovered, mut woken) = (0u64, 0u64, 0u64);
    while t0.elapsed() < Duration::from_secs(3) {
        let deadline = touchplan_ipc::monotonic_ns() + 20_000_000;
        let before = sent.load(Ordering::Relaxed);
        match waiter.wait(Some(deadline)).expect("wait") {
            Wake::Ready(r) if r.contains(token) => {
                woken += 1;
                listener.try_wait(|_| {}).expect("try_wait");
            }
            Wake::Deadline if sent.load(Ordering::Relaxed) > before + 10 => {
                // 20 ms without a wake-up while notifications kept coming: lost.
                lost += 1;
                let drained = listener.try_wait(|_| {}).expect("try_wait");
                if drained > 0 {
                    recovered += 1;
                }
            }
            _ => {}
        }
    }
    stop.store(true, Ordering::Relaxed);
    notifier.join().expect("notifier");
    let sent = sent.load(Ordering::Relaxed);
    eprintln!(
        "lost wake-ups: {lost} in 3 s ({woken} wake-ups, {sent} notifications); \
         recovered by the drain after the timeout: {recovered}"
    );
    assert!(woken > 100, "the listener was hardly woken: {woken}");
    // Every stall ended with the drain (the listener kept receiving afterwards): a lost
    // wake-up is a delay of one period, not the end of the stage.
    assert_eq!(lost, recovered, "a stall the drain did not end");
}
