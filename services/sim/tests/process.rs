//! The `touchplan-sim` binary answers every exchange, sends CAN frames, exits cleanly on SIGTERM.

mod common;

use common::{MS, ROOT, request};
use std::time::Duration;
use touchplan_ipc::{ProcessDataIn, topics};
use touchplan_runtime::create_node;
use touchplan_runtime::testing::{Guard, Sandbox, until};
use touchplan_sim::drive::{cw, mode};

#[test]
fn answers_every_exchange_and_exits_on_sigterm() {
    let sb = Sandbox::new("sim");
    let mut cmd = sb.command(env!("CARGO_BIN_EXE_touchplan-sim"));
    cmd.current_dir(ROOT)
        .args(["--power", "always-on", "--seed", "3"]);
    let mut child = Guard::spawn(cmd);

    let node = create_node("sim-test", &sb.settings).expect("node");
    let ns = &sb.namespace;
    let mut out_pub = topics::PROCESS_DATA_OUT.publisher(&node, ns).expect("pub");
    let out_event = topics::PROCESS_DATA_OUT_EVENT
        .notifier(&node, ns)
        .expect("notifier");
    let in_sub = topics::PROCESS_DATA_IN
        .subscriber(&node, ns, 2)
        .expect("sub");
    let can_sub = topics::CAN_BUS.subscriber(&node, ns, 64).expect("can");
    let relay_sub = topics::RELAY_STATE
        .subscriber(&node, ns, 16)
        .expect("relay");

    // Wait until the sim listens: its relay state shows up.
    until(Duration::from_secs(20), || relay_sub.next().ok().flatten()).expect("sim up");
    let mut frames = 0;
    for cycle in 1..=40u64 {
        let c = if cycle < 4 {
            [0, cw::SHUTDOWN, cw::SWITCH_ON][cycle as usize - 1]
        } else {
            cw::ENABLE_OPERATION
        };
        let out = request(cycle, 9, c, mode::CSV);
        out_pub.send(out).expect("send");
        out_event.notify().expect("notify");
        let a: ProcessDataIn =
            until(Duration::from_secs(5), || in_sub.next().ok().flatten()).expect("answer");
        assert_eq!(a.header.cycle, cycle);
        assert_eq!(a.count, 9);
        assert_eq!(a.working_counter, 27);
        assert_eq!(a.flags, ProcessDataIn::POWERED);
        if cycle > 4 {
            assert_eq!(a.drives[0].statusword & 0x6F, 0x27, "operation enabled");
        }
        while can_sub.next().ok().flatten().is_some() {
            frames += 1;
        }
        let _ = MS;
    }
    std::thread::sleep(Duration::from_millis(20));
    while can_sub.next().ok().flatten().is_some() {
        frames += 1;
    }
    assert!(frames >= 18, "{frames} CAN frames for 40 exchanges");
    // SAFETY: plain kill(2) on our own child.
    unsafe { libc::kill(child.pid(), libc::SIGTERM) };
    let (status, _) = child.wait_timeout(Duration::from_secs(10)).expect("exits");
    assert!(status.success(), "{status:?}");
}
