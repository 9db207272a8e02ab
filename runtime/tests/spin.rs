//! The waiter's optional spin before blocking (`TOUCHPLAN_SPIN_US`, `rt.spin_us` in a launch
//! file): an event that comes within the spin is caught without blocking, one that comes later
//! is waited for as without a spin, and the spin never passes the wait's deadline.

use std::os::fd::AsRawFd;
use std::os::unix::net::UnixDatagram;
use std::time::Duration;
use touchplan_ipc::monotonic_ns;
use touchplan_runtime::{Waiter, Wake};

fn waiter_with(spin_ns: u64) -> (Waiter, UnixDatagram, UnixDatagram) {
    let (tx, rx) = UnixDatagram::pair().expect("socket pair");
    let mut w = Waiter::without_signals().expect("waiter");
    w.set_spin_ns(spin_ns);
    w.attach_fd(rx.as_raw_fd()).expect("attach");
    (w, tx, rx)
}

#[test]
fn an_event_within_the_spin_is_caught_without_blocking() {
    // a spin far longer than the sender's delay, so that a loaded host still sends within it
    let (mut w, tx, rx) = waiter_with(200_000_000);
    let sender = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(2));
        tx.send(b"x").expect("send");
        tx
    });
    let wake = w.wait(None).expect("wait");
    assert!(matches!(wake, Wake::Ready(_)), "{wake:?}");
    let c = w.spin_counters();
    assert_eq!((c.caught, c.blocked), (1, 0), "{c:?}");
    assert!(c.spun_ns >= 1_000_000, "spun until the event came: {c:?}");
    let mut buf = [0u8; 4];
    rx.recv(&mut buf).expect("recv");
    drop(sender.join());
}

#[test]
fn an_event_after_the_spin_is_waited_for_blocking() {
    let (mut w, tx, _rx) = waiter_with(100_000);
    let sender = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(20));
        tx.send(b"x").expect("send");
        tx
    });
    let wake = w.wait(None).expect("wait");
    assert!(matches!(wake, Wake::Ready(_)), "{wake:?}");
    let c = w.spin_counters();
    assert_eq!((c.caught, c.blocked), (0, 1), "{c:?}");
    // the spin's length, give or take a preemption of this thread
    assert!(c.spun_ns >= 100_000, "{c:?}");
    drop(sender.join());
}

#[test]
fn the_spin_ends_at_the_deadline() {
    let (mut w, _tx, _rx) = waiter_with(10_000_000_000);
    let t0 = monotonic_ns();
    let wake = w.wait(Some(t0 + 3_000_000)).expect("wait");
    let waited = monotonic_ns() - t0;
    assert_eq!(wake, Wake::Deadline);
    assert!(waited >= 3_000_000, "{waited} ns");
    // not the spin's 10 s: the deadline's 3 ms (a bound no host stall reaches)
    assert!(waited < 5_000_000_000, "{waited} ns");
}

#[test]
fn without_a_spin_nothing_is_spun() {
    let (mut w, tx, _rx) = waiter_with(0);
    tx.send(b"x").expect("send");
    assert!(matches!(w.wait(None).expect("wait"), Wake::Ready(_)));
    assert_eq!(w.spin_counters(), Default::default());
}
