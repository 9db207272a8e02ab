//! The stage (`touchplan-ethercat`, its own process, backend ethercrab) against the SubDevice
//! emulator over raw Ethernet on a veth pair in a network namespace of its own: the real
//! socket, the real timer, iceoryx2 to the test (which plays planner and supervisor).
//!
//! Needs root (network namespaces, raw sockets) and iproute2: without them each test prints
//! `SKIP` and passes. The namespace and the veth pair are removed when the test ends, however
//! it ends (a guard).
//!
//! - csv: discovery of the topology, PRE-OP/SAFE-OP/OP, SYNC0 active in the emulator,
//!   Operation enabled, motion; a late reply every 100 cycles for 2 s (no Fault, no bus loss);
//!   unplug -> Fault with `BUS_LOST` within the configured time -> replug -> re-initialised,
//!   the drives held disabled -> a power cut and energize on `power/command` -> enabled; SIGTERM
//!   ends the stage with exit 0.
//! - csp: the same bus, cyclic synchronous position: enabled and moving.

#![allow(clippy::needless_range_loop)] // joints are indexed in several arrays at once

mod support;

use std::time::Duration;
use support::veth::{Harness, stage_ready};
use support::*;
use touchplan_ecat_emu::runner::{Control, RunOptions};
use touchplan_ethercat::cycle::{BUS_LOST, ENABLE_INHIBITED};
use touchplan_ethercat::errors;
use touchplan_ipc::{JointState, StageState, monotonic_ns};

#[test]
fn csv_late_replies_unplug_replug_and_power_on() {
    let Some(mut h) = Harness::up("ecat-veth-csv", "csv", "", RunOptions::default(), "warn") else {
        return;
    };
    stage_ready(&mut h);
    let stats = h.emu.stats();
    for (i, sd) in stats["subdevices"]
        .as_array()
        .expect("subdevices")
        .iter()
        .enumerate()
    {
        assert_eq!(sd["al_state"], 8, "SubDevice {i} in OP: {sd}");
        if (1..=3).contains(&i) {
            assert_eq!(sd["sync_mode"], 2, "{sd}");
            assert_eq!(sd["dc"]["sync0_running"], true, "SYNC0 active: {sd}");
        }
    }
    // motion
    let p0 = h.last.position;
    h.velocity = 0.5;
    h.run(Duration::from_millis(500), |_, _, _| None::<()>);
    h.velocity = 0.0;
    for j in 0..JOINTS {
        let moved = h.last.position[j] - p0[j];
        assert!(moved > 0.1 && moved < 0.35, "joint {j} moved {moved}");
    }
    // a late reply every 100 cycles for 2 s
    h.emu.send(Control::Delay {
        us: 3000,
        every: 100,
    });
    let bad = h.run(Duration::from_secs(2), |s, st, _| {
        (s.flags & BUS_LOST != 0 || st == StageState::Fault).then_some((s.flags, st))
    });
    h.emu.send(Control::DelayOff);
    assert_eq!(bad, None, "late replies must not lose the bus");
    let delayed = h.emu.stats()["bus"]["delayed"].as_u64().unwrap_or(0);
    assert!(delayed >= 15, "{delayed} replies held back");
    // unplug: Fault with BUS_LOST after bus_lost_ms (200) plus this host's slack
    let t_unplug = monotonic_ns();
    h.emu.send(Control::Unplug(0));
    let fault = h.run(Duration::from_secs(5), |s, st, code| {
        (st == StageState::Fault && code == errors::BUS_LOST && s.flags & BUS_LOST != 0)
            .then(monotonic_ns)
    });
    let fault = fault.expect("Fault with BUS_LOST after the unplug");
    eprintln!(
        "unplug -> Fault (BUS_LOST): {:.1} ms",
        (fault - t_unplug) as f64 / 1e6
    );
    assert!(
        fault - t_unplug >= 195_000_000,
        "not before bus_lost_ms (200)"
    );
    // replug: re-initialised, held disabled
    std::thread::sleep(Duration::from_millis(200));
    let t_replug = monotonic_ns();
    h.emu.send(Control::Replug);
    let back = h.run(Duration::from_secs(30), |s, _, _| {
        (s.flags & (BUS_LOST | JointState::INPUTS_STALE) == 0).then(monotonic_ns)
    });
    let back = back.expect("re-initialised after the replug");
    eprintln!(
        "replug -> process data again: {:.1} ms",
        (back - t_replug) as f64 / 1e6
    );
    h.velocity = 0.3;
    let enabled = h.run(Duration::from_millis(500), |s, _, _| {
        (s.flags & JointState::ENABLED != 0).then_some(())
    });
    assert_eq!(enabled, None, "the drives must not enable by themselves");
    assert_ne!(h.last.flags & ENABLE_INHIBITED, 0);
    // the emulated drives faulted on their watchdog meanwhile (0x6007 = 1): JointState flags
    // the fault, the stage is Degraded with ENABLE_INHIBITED (the supervisor may power on)
    assert_ne!(
        h.last.flags & JointState::FAULT,
        0,
        "the watchdog faults are shown"
    );
    assert_eq!(
        (h.state, h.code),
        (StageState::Degraded, errors::ENABLE_INHIBITED)
    );
    // the explicit power-on: a cut, then energize
    h.power(false);
    h.run(Duration::from_millis(20), |_, _, _| None::<()>);
    h.power(true);
    let enabled = h.run(Duration::from_secs(3), |s, _, _| {
        (s.flags & JointState::ENABLED != 0).then_some(())
    });
    assert!(
        enabled.is_some(),
        "enabled after power on: {:x?}",
        &h.last.statusword[..JOINTS]
    );
    assert_eq!(h.last.flags & ENABLE_INHIBITED, 0);
    // SIGTERM: exit 0
    // SAFETY: signalling our own child.
    unsafe { libc::kill(h.child.pid(), libc::SIGTERM) };
    let (status, _) = h.child.wait_timeout(Duration::from_secs(10)).expect("exit");
    assert!(status.success(), "{status:?}");
    // The stage left nothing behind (the test's own node goes first).
    let Harness {
        js,
        hb,
        cmd,
        power,
        waiter,
        cycle_ev,
        node,
        sb,
        ..
    } = h;
    drop((js, hb, cmd, power, waiter, cycle_ev, node));
    assert!(sb.leftovers().is_empty(), "{:?}", sb.leftovers());
}

#[test]
fn csp_enables_and_moves() {
    let Some(mut h) = Harness::up("ecat-veth-csp", "csp", "", RunOptions::default(), "warn") else {
        return;
    };
    stage_ready(&mut h);
    let p0 = h.last.position;
    h.velocity = -0.4;
    h.run(Duration::from_millis(500), |_, _, _| None::<()>);
    for j in 0..JOINTS {
        let moved = h.last.position[j] - p0[j];
        assert!(moved < -0.08 && moved > -0.3, "joint {j} moved {moved}");
    }
    assert!(matches!(
        h.state,
        StageState::Running | StageState::Degraded
    ));
    // SAFETY: signalling our own child.
    unsafe { libc::kill(h.child.pid(), libc::SIGTERM) };
    let (status, _) = h.child.wait_timeout(Duration::from_secs(10)).expect("exit");
    assert!(status.success(), "{status:?}");
}
