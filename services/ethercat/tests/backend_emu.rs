//! The ethercrab backend against the SubDevice emulator, in process: the backend's frames go
//! over an in-process wire to an emulator thread (`touchplan-ecat-emu`), so this runs without
//! root and without a network namespace (`ethercrab_veth.rs` runs the same over a veth pair
//! with the stage as its own process).
//!
//! One bus, the issue's topology: a coupler, two drives (one of them without 0x6007, found by
//! identity), a two-axis drive, a fixed-PDO drive, an I/O terminal; DC SYNC0 on four axes.
//! In order: bring-up to OP (checked in the emulator: every SubDevice in OP, sync mode 2 and
//! SYNC0 running on the DC drives, the fixed drive's mapping untouched), Operation enabled and
//! motion in csv, named I/O, the phase lock, a late reply every 100 cycles (no loss of the
//! bus), unplug -> bus lost after the configured 200 ms -> replug -> re-initialised, the
//! drives held disabled until permitted.

#![allow(clippy::needless_range_loop)] // joints are indexed in several arrays at once

mod support;

#[global_allocator]
static ALLOC: touchplan_runtime::alloc::CyclicAlloc = touchplan_runtime::alloc::CyclicAlloc;

use std::time::Duration;
use support::*;
use touchplan_drive::{AxisInputs, AxisOutputs};
use touchplan_ethercat::backend::Backend;
use touchplan_ethercat::backend::ethercrab::EthercrabBackend;
use touchplan_ethercat::clock::SteeredTimer;
use touchplan_ethercat::config::EthercatConfig;
use touchplan_ethercat::cycle::{Cycle, CycleConfig, ENABLE_INHIBITED};
use touchplan_ipc::{JointCommand, JointState, MAX_JOINTS, StageState, monotonic_ns};

struct Rig {
    backend: EthercrabBackend,
    cycle: Cycle,
    timer: SteeredTimer,
    k: u64,
    out: [AxisOutputs; MAX_JOINTS],
    inp: [AxisInputs; MAX_JOINTS],
    last: JointState,
    misses: u64,
    lost_at: Option<u64>,
    phase_errors: Vec<i64>,
}

impl Rig {
    fn wait_tick(&mut self) -> u64 {
        loop {
            if let Some(t) = self.timer.try_tick().expect("timer") {
                self.k = t.index + 1;
                return t.scheduled_ns;
            }
            std::thread::sleep(Duration::from_micros(50));
        }
    }

    /// Until the bus is up: the backend alone (as the stage does before Ready).
    fn bring_up(&mut self, within: Duration) -> Duration {
        let t0 = monotonic_ns();
        while !self.backend.bus_up() {
            assert!(
                monotonic_ns() - t0 < within.as_nanos() as u64,
                "bus not up within {within:?}: {:?} {:?}",
                self.backend.counters(),
                self.backend.driver_counters()
            );
            let t = self.wait_tick();
            self.backend
                .exchange(self.k, t, &self.out[..JOINTS], &mut self.inp[..JOINTS])
                .expect("exchange");
            self.timer
                .steer(self.backend.take_tick_correction_ns())
                .expect("steer");
        }
        Duration::from_nanos(monotonic_ns() - t0)
    }

    fn tick(&mut self, v: Option<f64>) -> JointState {
        let t = self.wait_tick();
        let cmd = v.map(|v| {
            let mut c = JointCommand {
                count: JOINTS as u32,
                mode: JointCommand::VELOCITY,
                ..Default::default()
            };
            c.header.cycle = self.k - 1;
            c.velocity[..JOINTS].fill(v);
            c
        });
        self.cycle.prepare(self.k, cmd.as_ref(), &mut self.out);
        let s = self
            .backend
            .exchange(self.k, t, &self.out[..JOINTS], &mut self.inp[..JOINTS])
            .expect("exchange");
        if !s.working_counter_ok {
            self.misses += 1;
        }
        self.last = self.cycle.finish(self.k, t, &self.inp[..JOINTS], s);
        if self.cycle.bus_lost() && self.lost_at.is_none() {
            self.lost_at = Some(monotonic_ns());
        }
        self.timer
            .steer(self.backend.take_tick_correction_ns())
            .expect("steer");
        if let Some(l) = self.backend.phase_lock() {
            self.phase_errors.push(l.last_error_ns);
        }
        self.last
    }

    fn until(
        &mut self,
        cycles: usize,
        v: Option<f64>,
        mut f: impl FnMut(&JointState, &Cycle) -> bool,
    ) -> Option<usize> {
        for i in 0..cycles {
            let s = self.tick(v);
            if f(&s, &self.cycle) {
                return Some(i);
            }
        }
        None
    }
}

#[test]
fn the_backend_runs_the_mixed_bus_survives_late_replies_and_reinitialises() {
    let dir = TempDir::new("ecat-mem");
    let path = write_config(&dir.0, "mem", "csv", true, "");
    let cfg = EthercatConfig::load(&path).expect("config");
    let limits = cfg.joint_limits().expect("limits");
    let (emu, wire) = MemEmulator::start(&devices());
    let backend = EthercrabBackend::with_wire(&cfg, Box::new(wire)).expect("backend");
    let mut r = Rig {
        backend,
        cycle: Cycle::new(&CycleConfig::from_config(&cfg, &limits)).expect("cycle"),
        timer: SteeredTimer::new(1_000_000).expect("timer"),
        k: 0,
        out: [AxisOutputs::default(); MAX_JOINTS],
        inp: [AxisInputs::default(); MAX_JOINTS],
        last: JointState::default(),
        misses: 0,
        lost_at: None,
        phase_errors: Vec::with_capacity(100_000),
    };
    let up = r.bring_up(Duration::from_secs(30));
    eprintln!("bring-up to OP: {up:?}");
    {
        let b = emu.bus.lock().expect("bus");
        for e in &b.escs {
            assert_eq!(e.al_state(), 8, "{} in OP", e.spec.name);
        }
        for i in [1, 2, 3] {
            let e = &b.escs[i];
            assert_eq!(
                e.od.uint(0x1C32, 1),
                2,
                "{}: sync mode DC SYNC0",
                e.spec.name
            );
            assert!(e.clock.sync0_running, "{}: SYNC0 running", e.spec.name);
            assert_eq!(e.clock.sync0_cycle, 1_000_000);
        }
        let fixed = &b.escs[4];
        assert!(!fixed.clock.sync0_running, "no [dc] for the fixed drive");
        assert_eq!(
            fixed.od.uint(0x1A00, 0),
            6,
            "the fixed mapping is untouched"
        );
        // drive A got the stage's mapping (4 entries) and 0x6007 = 1
        assert_eq!(b.escs[1].od.uint(0x1600, 0), 4);
        assert_eq!(b.escs[1].od.int(0x6007, 0), 1);
        assert_eq!(b.escs[3].od.uint(0x1C12, 2), 0x1610, "second axis assigned");
    }
    // Operation enabled, then motion
    let enabled = r.until(200, None, |s, _| s.flags & JointState::ENABLED != 0);
    assert!(enabled.is_some(), "drives enabled: {:?}", r.last.statusword);
    let p0 = r.last.position;
    let t0 = monotonic_ns();
    for _ in 0..300 {
        r.tick(Some(0.5));
    }
    let elapsed = (monotonic_ns() - t0) as f64 * 1e-9;
    for j in 0..JOINTS {
        let moved = r.last.position[j] - p0[j];
        // 0.5 rad/s for the time it took (the emulated axes integrate real time), less the
        // drives' start-up lag and a cycle of reply delay
        let expect = 0.5 * elapsed;
        assert!(
            moved > expect - 0.03 && moved < expect + 0.005,
            "joint {j} moved {moved} in {elapsed} s"
        );
    }
    assert_eq!(r.cycle.stage_state(), StageState::Running);
    // the cyclic path allocates nothing (this thread: cycle, backend, wire end)
    for _ in 0..50 {
        r.tick(Some(0.1));
    }
    let before = touchplan_runtime::alloc::CyclicAlloc::thread_system_allocations();
    for _ in 0..500 {
        r.tick(Some(0.1));
    }
    let allocs = touchplan_runtime::alloc::CyclicAlloc::thread_system_allocations() - before;
    assert_eq!(allocs, 0, "allocations in 500 cycles");
    let io: Vec<(String, u8)> = r
        .backend
        .named_io()
        .map(|(n, v)| (n.to_string(), v))
        .collect();
    assert_eq!(
        io,
        [("io_in0".to_string(), 0xFF), ("io_in1_bit3".to_string(), 1)],
        "inverted zero outputs"
    );
    // the phase lock holds the cycle frame at the reference's SYNC0 although the reference runs
    // 50 ppm fast (unlocked, the phase would drift 50 us per second from an arbitrary start):
    // the median of the signed error of the last 500 cycles is within a tenth of a cycle (this
    // test thread has no real-time priority: its wake-up jitter is in every single error and
    // averages out)
    let mut tail: Vec<i64> = r.phase_errors.iter().rev().take(500).copied().collect();
    tail.sort_unstable();
    let median = tail[tail.len() / 2];
    let spread = tail[tail.len() * 9 / 10] - tail[tail.len() / 10];
    eprintln!("phase error: median {median} ns, p10..p90 spread {spread} ns");
    assert!(
        median.abs() < 100_000,
        "phase held at the target: median {median} ns"
    );
    // a baseline of 1000 cycles, then 1000 with a late reply every 100 frames: missed cycles,
    // never the bus (this host's own misses are the baseline)
    let (m0, l0) = (r.misses, r.backend.counters().late);
    for _ in 0..1000 {
        r.tick(Some(0.0));
    }
    let (m1, l1) = (r.misses, r.backend.counters().late);
    let delayed0 = emu.bus.lock().expect("bus").stats.delayed;
    {
        let mut b = emu.bus.lock().expect("bus");
        b.faults.delay_us = 3000;
        b.faults.delay_every = 100;
    }
    for _ in 0..1000 {
        r.tick(Some(0.0));
        assert!(!r.cycle.bus_lost(), "a late reply must not lose the bus");
    }
    emu.bus.lock().expect("bus").faults.delay_every = 0;
    for _ in 0..10 {
        r.tick(Some(0.0)); // the last held reply comes back
    }
    let injected = emu.bus.lock().expect("bus").stats.delayed - delayed0;
    let (m2, l2) = (r.misses, r.backend.counters().late);
    eprintln!(
        "baseline: {} missed, {} late; with {injected} replies held 3 ms: {} missed, {} late (dropped)",
        m1 - m0,
        l1 - l0,
        m2 - m1,
        l2 - l1
    );
    assert!(injected >= 9, "{injected}");
    assert!(
        l2 - l1 >= injected,
        "every held reply came back late and was dropped"
    );
    assert!(m2 - m1 >= injected, "each cost its cycle");
    // dropped frames and wrong working counters: missed cycles, counted, never the bus
    let (timeouts, bad) = (r.backend.counters().timeouts, r.backend.counters().bad_wkc);
    emu.bus.lock().expect("bus").faults.drop_next = 5;
    for _ in 0..20 {
        r.tick(Some(0.0));
    }
    emu.bus.lock().expect("bus").faults.wkc_next = 5;
    for _ in 0..20 {
        r.tick(Some(0.0));
        assert!(!r.cycle.bus_lost());
    }
    assert!(r.backend.counters().timeouts >= timeouts + 5);
    // five corrupted in the emulator; the backend saw those that came back in time
    assert_eq!(emu.bus.lock().expect("bus").stats.wkc_corrupted, 5);
    let seen = r.backend.counters().bad_wkc - bad;
    assert!(
        (1..=5).contains(&seen),
        "{seen} wrong working counters seen"
    );
    // Running again once the exchanges are good (a loaded host may time out a few more
    // exchanges after the injected faults: `miss_limit` of them in a row hold the stage
    // Degraded until the next good one)
    let running = r.until(500, Some(0.0), |_, c| {
        c.stage_state() == StageState::Running
    });
    assert!(running.is_some(), "{:?}", r.cycle.stage_state());
    // unplug: bus lost after ~200 ms, Fault, drive states unknown
    let t_unplug = monotonic_ns();
    emu.bus.lock().expect("bus").unplug(0, t_unplug);
    let lost = r.until(2000, Some(0.0), |_, c| c.bus_lost());
    assert!(lost.is_some(), "bus lost after unplug");
    let to_fault = r.lost_at.expect("lost") - t_unplug;
    eprintln!(
        "unplug -> bus lost (Fault): {:.1} ms",
        to_fault as f64 / 1e6
    );
    assert!(
        to_fault >= 195_000_000,
        "not before bus_lost_ms (200): {to_fault}"
    );
    assert_eq!(r.cycle.stage_state(), StageState::Fault);
    // the emulated drives' watchdog (50 ms) took them out of OP meanwhile
    std::thread::sleep(Duration::from_millis(100));
    let t_replug = monotonic_ns();
    emu.bus.lock().expect("bus").replug(t_replug);
    let mut op_at = None;
    for _ in 0..20_000 {
        r.tick(Some(0.0));
        if r.backend.bus_up() && !r.cycle.bus_lost() {
            op_at = Some(monotonic_ns());
            break;
        }
    }
    let op_at = op_at.unwrap_or_else(|| panic!("not re-initialised: {:?}", r.backend.counters()));
    eprintln!("replug -> OP: {:.1} ms", (op_at - t_replug) as f64 / 1e6);
    for _ in 0..300 {
        let s = r.tick(Some(0.3));
        assert_eq!(s.flags & JointState::ENABLED, 0, "not enabled by itself");
    }
    assert!(!r.cycle.bus_lost());
    assert!(r.cycle.enable_inhibited());
    assert_ne!(r.last.flags & ENABLE_INHIBITED, 0);
    assert_eq!(
        r.last.flags & JointState::ENABLED,
        0,
        "not enabled by itself"
    );
    assert_eq!(r.backend.counters().ups, 2);
    // permitted: enabled again (fault resets included)
    r.cycle.permit_enable();
    let enabled = r.until(500, Some(0.0), |s, _| s.flags & JointState::ENABLED != 0);
    assert!(
        enabled.is_some(),
        "enabled after the permit: {:x?}",
        &r.last.statusword[..JOINTS]
    );
    drop(emu);
}

/// Cyclic synchronous torque end to end: two drives mapping 0x6071/0x6077, the stage's velocity
/// loop drives the emulated axes (no DC).
#[test]
fn cst_moves_the_emulated_axes() {
    let dir = TempDir::new("ecat-mem-cst");
    let drives = (0..JOINTS)
        .map(|i| {
            format!(
                r#"
[[drive]]
joint = "joint{}"
bus_position = {i}
counts_per_unit = {COUNTS}
sm_watchdog_ms = 50.0
torque = {{ gain = 400.0, max_permille = 300 }}
[drive.pdo]
outputs = [ {{ index = 0x6040, bits = 16 }}, {{ index = 0x6071, bits = 16 }}, {{ index = 0x6060, bits = 8 }} ]
inputs = [ {{ index = 0x6041, bits = 16 }}, {{ index = 0x6064, bits = 32 }}, {{ index = 0x606C, bits = 32 }}, {{ index = 0x6077, bits = 16 }} ]
"#,
                i + 1
            )
        })
        .collect::<String>();
    let path = write_config(&dir.0, "mem", "cst", false, "");
    std::fs::write(dir.0.join("drives.toml"), drives).expect("drives");
    let cfg = EthercatConfig::load(&path).expect("config");
    let limits = cfg.joint_limits().expect("limits");
    // 1000 counts/s^2 per 0.1 % of torque: with the gain above, the loop's gain per cycle is
    // 400 * 1000 * 1e-3 / 10000 = 0.04 (stable, ~25 ms); friction 5/s leaves v = 0.356 rad/s
    // for 0.4 commanded
    let specs: Vec<_> = (0..JOINTS)
        .map(|i| {
            let mut d = touchplan_ecat_emu::device::DeviceSpec::drive(&format!("EMU-CST-{i}"));
            d.physics.accel_per_permille = 1000.0;
            d
        })
        .collect();
    let (emu, wire) = MemEmulator::start(&specs);
    let mut r = Rig {
        backend: EthercrabBackend::with_wire(&cfg, Box::new(wire)).expect("backend"),
        cycle: Cycle::new(&CycleConfig::from_config(&cfg, &limits)).expect("cycle"),
        timer: SteeredTimer::new(1_000_000).expect("timer"),
        k: 0,
        out: [AxisOutputs::default(); MAX_JOINTS],
        inp: [AxisInputs::default(); MAX_JOINTS],
        last: JointState::default(),
        misses: 0,
        lost_at: None,
        phase_errors: Vec::with_capacity(10_000),
    };
    r.bring_up(Duration::from_secs(30));
    assert!(
        r.until(200, None, |s, _| s.flags & JointState::ENABLED != 0)
            .is_some(),
        "enabled in cst"
    );
    for _ in 0..400 {
        r.tick(Some(0.4));
    }
    let b = emu.bus.lock().expect("bus");
    for (j, e) in b.escs.iter().enumerate() {
        let f = e.app.axes()[0].feedback();
        assert_eq!(f.mode_display, 10, "cst");
        let v = r.last.velocity[j];
        assert!(
            (0.25..0.55).contains(&v),
            "joint {j}: velocity {v} for 0.4 commanded"
        );
    }
    assert!(r.out[..JOINTS].iter().all(|o| o.mode == 10));
}

/// Repeated unplug/replug with replies held back (`cargo test -- --ignored reinit`): every
/// re-initialisation must come back.
#[test]
#[ignore = "stress: run by hand"]
fn reinit_stress() {
    let dir = TempDir::new("ecat-mem-stress");
    let path = write_config(&dir.0, "mem", "csv", true, "");
    let cfg = EthercatConfig::load(&path).expect("config");
    let limits = cfg.joint_limits().expect("limits");
    let (emu, wire) = MemEmulator::start(&devices());
    let mut r = Rig {
        backend: EthercrabBackend::with_wire(&cfg, Box::new(wire)).expect("backend"),
        cycle: Cycle::new(&CycleConfig::from_config(&cfg, &limits)).expect("cycle"),
        timer: SteeredTimer::new(1_000_000).expect("timer"),
        k: 0,
        out: [AxisOutputs::default(); MAX_JOINTS],
        inp: [AxisInputs::default(); MAX_JOINTS],
        last: JointState::default(),
        misses: 0,
        lost_at: None,
        phase_errors: Vec::with_capacity(1_000_000),
    };
    r.bring_up(Duration::from_secs(30));
    {
        let mut b = emu.bus.lock().expect("bus");
        b.faults.delay_us = 3000;
        b.faults.delay_every = 37;
    }
    for round in 0..20 {
        let t = monotonic_ns();
        emu.bus.lock().expect("bus").unplug(0, t);
        r.until(5000, Some(0.0), |_, c| c.bus_lost()).expect("lost");
        // replug at a random-ish moment into the re-initialisation attempts
        for _ in 0..(round * 37 % 400) {
            r.tick(Some(0.0));
        }
        emu.bus.lock().expect("bus").replug(monotonic_ns());
        let t0 = monotonic_ns();
        let mut ok = false;
        for _ in 0..10_000 {
            r.tick(Some(0.0));
            if r.backend.bus_up() && !r.cycle.bus_lost() {
                ok = true;
                break;
            }
        }
        eprintln!(
            "round {round}: back after {:.0} ms; {:?} {:?}",
            (monotonic_ns() - t0) as f64 / 1e6,
            r.backend.counters(),
            r.backend.driver_counters()
        );
        assert!(ok, "round {round}: not re-initialised in 10 s");
    }
}
