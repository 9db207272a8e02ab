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

use std::time::{Duration, Instant};
use support::*;
use touchplan_ecat_emu::netns::Netns;
use touchplan_ecat_emu::runner::{Control, RunOptions};
use touchplan_ecat_emu::thread::EmuThread;
use touchplan_ethercat::cycle::{BUS_LOST, ENABLE_INHIBITED};
use touchplan_ethercat::errors;
use touchplan_ipc::testing::{Guard, Sandbox};
use touchplan_ipc::{
    Heartbeat, JointCommand, JointState, PowerCommand, StageState, Waiter, Wake, create_node,
    monotonic_ns, topics,
};

// Fields drop in order: the stage first, then the emulator, the test's ports and node, the
// sandbox (its iceoryx2 root), the namespace.
struct Harness {
    child: Guard,
    emu: EmuThread,
    js: touchplan_ipc::Subscriber<JointState>,
    hb: touchplan_ipc::Subscriber<Heartbeat>,
    cmd: touchplan_ipc::Publisher<JointCommand>,
    power: touchplan_ipc::Publisher<PowerCommand>,
    waiter: Waiter,
    cycle_ev: touchplan_ipc::iceoryx2::port::listener::Listener<touchplan_ipc::Service>,
    token: touchplan_ipc::Token,
    last: JointState,
    state: StageState,
    code: u32,
    velocity: f64,
    node: Option<touchplan_ipc::IoxNode>,
    sb: Sandbox,
    _dir: TempDir,
    _ns: Netns,
}

impl Harness {
    fn up(tag: &str, mode: &str) -> Option<Self> {
        let ns = match Netns::create() {
            Ok(ns) => ns,
            Err(e) => {
                eprintln!("SKIP: no network namespace with a veth pair here ({e})");
                return None;
            }
        };
        let emu = EmuThread::spawn(
            Some(&ns),
            devices(),
            ns.subdevice_end(),
            RunOptions::default(),
        )
        .expect("emulator");
        let dir = TempDir::new(tag);
        let cfg = write_config(&dir.0, ns.main_end(), mode, true, "");
        let sb = Sandbox::new(tag);
        let node = create_node("tester", &sb.settings).expect("node");
        let n = &sb.namespace;
        let js = topics::JOINT_STATE.subscriber(&node, n, 64).expect("js");
        let hb = topics::HEARTBEAT.subscriber(&node, n, 256).expect("hb");
        let cmd = topics::JOINT_COMMAND.publisher(&node, n).expect("cmd");
        let power = topics::POWER_COMMAND.publisher(&node, n).expect("power");
        let cycle_ev = topics::CYCLE.listener(&node, n).expect("cycle");
        let mut waiter = Waiter::without_signals().expect("waiter");
        let token = waiter.attach(&cycle_ev).expect("attach");
        let mut c = sb.command("ip");
        c.args([
            "netns",
            "exec",
            ns.name(),
            env!("CARGO_BIN_EXE_touchplan-ethercat"),
            "--config",
        ])
        .arg(&cfg)
        .env("TOUCHPLAN_LOG", "info");
        let child = Guard::spawn(c);
        Some(Self {
            child,
            emu,
            js,
            hb,
            cmd,
            power,
            waiter,
            cycle_ev,
            token,
            last: JointState::default(),
            state: StageState::Starting,
            code: 0,
            velocity: 0.0,
            node: Some(node),
            sb,
            _dir: dir,
            _ns: ns,
        })
    }

    /// Serves the stage for `d`: answers every JointState with a velocity command (the
    /// planner), reads heartbeats; `f` sees every JointState with the stage's state and error
    /// code, and ends early with `Some`.
    fn run<T>(
        &mut self,
        d: Duration,
        mut f: impl FnMut(&JointState, StageState, u32) -> Option<T>,
    ) -> Option<T> {
        let end = Instant::now() + d;
        while Instant::now() < end {
            let deadline = monotonic_ns() + 5_000_000;
            if let Ok(Wake::Ready(r)) = self.waiter.wait(Some(deadline))
                && r.contains(self.token)
            {
                let _ = self.cycle_ev.try_wait(|_| {});
            }
            let (mut state, mut code) = (self.state, self.code);
            let _ = self.hb.for_each(|h| {
                if touchplan_ipc::read_name(&h.stage) == "ethercat" {
                    if let Some(s) = StageState::from_code(h.state) {
                        state = s;
                    }
                    code = h.error_code;
                }
            });
            (self.state, self.code) = (state, code);
            let mut out = None;
            while let Ok(Some(s)) = self.js.next() {
                self.last = s;
                let mut c = JointCommand {
                    count: JOINTS as u32,
                    mode: JointCommand::VELOCITY,
                    ..Default::default()
                };
                c.header.cycle = s.header.cycle;
                c.velocity[..JOINTS].fill(self.velocity);
                let _ = self.cmd.send(c);
                if out.is_none() {
                    out = f(&s, self.state, self.code);
                }
            }
            if out.is_some() {
                return out;
            }
            if let Some(Ok(Some(st))) = self.child.0.as_mut().map(|c| c.try_wait()) {
                panic!("the stage exited: {st:?}");
            }
        }
        None
    }

    fn power(&mut self, energize: bool) {
        let mut p = PowerCommand {
            energize: u32::from(energize),
            timeout_ns: 100_000_000,
            ..Default::default()
        };
        p.header.t_produced_ns = monotonic_ns();
        self.power.send(p).expect("power");
    }
}

fn stage_ready(h: &mut Harness) {
    let t0 = Instant::now();
    let up = h.run(Duration::from_secs(60), |_, _, _| Some(()));
    assert!(
        up.is_some(),
        "the stage did not come up: state {:?}, code {:#x}",
        h.state,
        h.code
    );
    eprintln!("stage start to the first JointState: {:?}", t0.elapsed());
    let enabled = h.run(Duration::from_secs(5), |s, _, _| {
        (s.flags & JointState::ENABLED != 0).then_some(())
    });
    assert!(
        enabled.is_some(),
        "not enabled: {:x?}",
        &h.last.statusword[..JOINTS]
    );
}

#[test]
fn csv_late_replies_unplug_replug_and_power_on() {
    let Some(mut h) = Harness::up("ecat-veth-csv", "csv") else {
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
    // unplug: Fault with BUS_LOST within bus_lost_ms (100) plus this host's slack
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
    assert!(fault - t_unplug >= 95_000_000);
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
    // the emulated drives faulted on their watchdog meanwhile (0x6007 = 1): the stage reports
    // that fault truthfully (its 0x603F code) and keeps them disabled, or, without a fault,
    // ENABLE_INHIBITED
    let watchdog_fault = 0x8100;
    assert!(
        (h.state == StageState::Fault && h.code == watchdog_fault)
            || (h.state == StageState::Degraded && h.code == errors::ENABLE_INHIBITED),
        "state {:?} code {:#x}",
        h.state,
        h.code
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
    let Some(mut h) = Harness::up("ecat-veth-csp", "csp") else {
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
