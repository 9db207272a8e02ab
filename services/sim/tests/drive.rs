//! The CiA 402 drive model: state machine, lag, limits, quantization, watchdog, power.

mod common;

use common::*;
use touchplan_ipc::{DriveOutputs, SimControl};
use touchplan_sim::drive::{State, cw, error_code, mode, sw};
use touchplan_sim::{Drive, DriveParams, Sim};

fn params() -> DriveParams {
    DriveParams {
        counts_per_unit: 10_000.0,
        sign: 1.0,
        offset: 0.0,
        tau_s: 0.010,
        lower: -1.0,
        upper: 1.0,
        max_velocity: 2.0,
        quick_stop_decel: 10.0,
        watchdog_ns: 100 * MS,
        velocity_window: 0.01,
        position_window: 0.001,
    }
}

fn out(controlword: u16, m: i8, velocity: i32, position: i32) -> DriveOutputs {
    DriveOutputs {
        controlword,
        mode: m,
        target_velocity: velocity,
        target_position: position,
        ..Default::default()
    }
}

const STATE_MASK: u16 = 0x006F;

fn enabled_drive(p: DriveParams) -> Drive {
    let mut d = Drive::new(p, 0.0, 1e-3);
    for c in [0, cw::SHUTDOWN, cw::SWITCH_ON, cw::ENABLE_OPERATION] {
        d.step(&out(c, mode::CSV, 0, 0), true);
    }
    assert_eq!(d.state(), State::OperationEnabled);
    d
}

#[test]
fn state_machine_transitions_and_statuswords() {
    let mut d = Drive::new(params(), 0.0, 1e-3);
    let s = d.step(&out(0, mode::CSV, 0, 0), false);
    assert_eq!(d.state(), State::NotReadyToSwitchOn);
    assert_eq!(s.statusword & (STATE_MASK | sw::VOLTAGE_ENABLED), 0);
    let steps: [(u16, State, u16); 9] = [
        (0, State::SwitchOnDisabled, 0x0040),
        (cw::SHUTDOWN, State::ReadyToSwitchOn, 0x0021),
        (cw::SWITCH_ON, State::SwitchedOn, 0x0023),
        (cw::ENABLE_OPERATION, State::OperationEnabled, 0x0027),
        (cw::SWITCH_ON, State::SwitchedOn, 0x0023), // disable operation (5)
        (cw::ENABLE_OPERATION, State::OperationEnabled, 0x0027),
        (cw::bit::ENABLE_VOLTAGE, State::QuickStopActive, 0x0007), // quick stop (11)
        (cw::ENABLE_OPERATION, State::OperationEnabled, 0x0027),   // (16), halted
        (cw::SHUTDOWN, State::ReadyToSwitchOn, 0x0021),            // (8)
    ];
    for (c, state, bits) in steps {
        let s = d.step(&out(c, mode::CSV, 0, 0), true);
        assert_eq!(d.state(), state, "after controlword {c:#06x}");
        assert_eq!(s.statusword & STATE_MASK, bits, "statusword in {state:?}");
        assert_ne!(s.statusword & sw::VOLTAGE_ENABLED, 0);
        assert_ne!(s.statusword & sw::REMOTE, 0);
    }
    // Disable voltage (7) from Ready to switch on.
    d.step(&out(0, mode::CSV, 0, 0), true);
    assert_eq!(d.state(), State::SwitchOnDisabled);
    // Switch on + enable from Ready in one exchange (3 + 4).
    d.step(&out(cw::SHUTDOWN, mode::CSV, 0, 0), true);
    let s = d.step(&out(cw::ENABLE_OPERATION, mode::CSV, 0, 0), true);
    assert_eq!(d.state(), State::OperationEnabled);
    assert_eq!(s.mode_display, mode::CSV);
    assert_ne!(s.statusword & sw::FOLLOWS_COMMAND, 0);
}

#[test]
fn fault_reaction_then_fault_reset_on_rising_edge_only() {
    let mut d = enabled_drive(params());
    // Get moving, then fault.
    for _ in 0..100 {
        d.step(&out(cw::ENABLE_OPERATION, mode::CSV, 10_000, 0), true);
    }
    assert!(d.velocity() > 0.9);
    d.inject_fault();
    assert_eq!(d.state(), State::FaultReactionActive);
    let mut n = 0;
    while d.state() == State::FaultReactionActive {
        let v = d.velocity();
        let s = d.step(&out(cw::ENABLE_OPERATION, mode::CSV, 10_000, 0), true);
        assert!(d.velocity() <= v, "decelerates");
        if d.state() == State::FaultReactionActive {
            assert_eq!(s.statusword & STATE_MASK, 0x000F);
        }
        n += 1;
        assert!(n < 1000);
    }
    // 1 rad/s at 10 rad/s^2: ~100 steps.
    assert!((90..=110).contains(&n), "{n} steps");
    let s = d.step(&out(cw::ENABLE_OPERATION, mode::CSV, 0, 0), true);
    assert_eq!(s.statusword & STATE_MASK, 0x0008);
    assert_eq!(s.error_code, error_code::INJECTED);
    // Reset refused while the cause is there.
    d.step(&out(cw::FAULT_RESET, mode::CSV, 0, 0), true);
    assert_eq!(d.state(), State::Fault);
    d.clear_fault();
    // Bit 7 still high: no rising edge, stays in Fault.
    d.step(&out(cw::FAULT_RESET, mode::CSV, 0, 0), true);
    assert_eq!(d.state(), State::Fault);
    d.step(&out(0, mode::CSV, 0, 0), true);
    let s = d.step(&out(cw::FAULT_RESET, mode::CSV, 0, 0), true);
    assert_eq!(d.state(), State::SwitchOnDisabled);
    assert_eq!(s.error_code, 0);
}

#[test]
fn velocity_step_response_is_first_order() {
    let p = params();
    let mut d = enabled_drive(p);
    let v_c = 0.5;
    let counts = (v_c * p.counts_per_unit) as i32;
    let mut q = 0.0;
    for k in 1..=100 {
        d.step(&out(cw::ENABLE_OPERATION, mode::CSV, counts, 0), true);
        let t = k as f64 * 1e-3;
        let model = v_c * (1.0 - (-t / p.tau_s).exp());
        assert!((d.velocity() - model).abs() < 1e-12, "k={k}");
        q += model * 1e-3;
        assert!((d.position() - q).abs() < 1e-12);
    }
    // At t = tau: 63.2 %.
}

#[test]
fn velocity_limit_and_hard_stop() {
    let p = params();
    let mut d = enabled_drive(p);
    let mut s = d.step(&out(cw::ENABLE_OPERATION, mode::CSV, 50 * 10_000, 0), true);
    assert_ne!(s.statusword & sw::INTERNAL_LIMIT, 0);
    for _ in 0..2000 {
        s = d.step(&out(cw::ENABLE_OPERATION, mode::CSV, 50 * 10_000, 0), true);
        assert!(d.velocity() <= p.max_velocity + 1e-12);
        assert!(d.position() <= p.upper);
    }
    assert_eq!(d.position(), p.upper);
    assert_eq!(d.velocity(), 0.0);
    assert_eq!(s.velocity_actual, 0);
    assert_eq!(s.position_actual, 10_000);
    assert_ne!(s.statusword & sw::INTERNAL_LIMIT, 0);
}

#[test]
fn csp_follows_the_target_with_lag_and_limit() {
    let p = params();
    let mut d = enabled_drive(p);
    // Small step: lagged; large step: velocity-limited.
    let s = d.step(&out(cw::ENABLE_OPERATION, mode::CSP, 0, 10), true);
    assert_eq!(s.mode_display, mode::CSP);
    let alpha = 1.0 - (-1e-3f64 / p.tau_s).exp();
    assert!((d.position() - 1e-3 * alpha).abs() < 1e-15);
    for _ in 0..2000 {
        d.step(&out(cw::ENABLE_OPERATION, mode::CSP, 0, 5_000), true);
        assert!(d.velocity().abs() <= p.max_velocity + 1e-9);
    }
    assert!((d.position() - 0.5).abs() < 1e-6);
    let s = d.step(&out(cw::ENABLE_OPERATION, mode::CSP, 0, 5_000), true);
    assert_ne!(s.statusword & sw::TARGET_REACHED, 0);
}

#[test]
fn encoder_quantization_and_scaling() {
    let p = DriveParams {
        counts_per_unit: 1000.0,
        sign: -1.0,
        offset: 0.25,
        ..params()
    };
    let mut d = Drive::new(p, 0.2504, 1e-3);
    let s = d.step(&out(0, mode::CSV, 0, 0), true);
    // counts = round(sign * (q - offset) * cpu) = round(-0.4) = 0
    assert_eq!(s.position_actual, 0);
    let mut d = Drive::new(p, 0.2516, 1e-3);
    let s = d.step(&out(0, mode::CSV, 0, 0), true);
    assert_eq!(s.position_actual, -2);
    assert_eq!(p.position_of(-2.0), 0.252);
}

#[test]
fn watchdog_faults_on_a_gap_between_exchanges() {
    let mut sim = Sim::new(&always_on(), 0).expect("sim");
    let mut cycle = 1;
    enable(&mut sim, &mut cycle);
    let n = sim.drive_count();
    let v = request(cycle, n, cw::ENABLE_OPERATION, mode::CSV);
    sim.step(&v, cycle * MS);
    assert!((0..n).all(|i| sim.drive(i).expect("drive").state() == State::OperationEnabled));
    // 99 ms gap: within the 100 ms watchdog.
    cycle += 99;
    sim.step(&v, cycle * MS);
    assert!((0..n).all(|i| sim.drive(i).expect("drive").state() == State::OperationEnabled));
    // 150 ms gap: every drive in fault.
    cycle += 150;
    let (answer, _) = sim.step(&v, cycle * MS);
    for i in 0..n {
        assert_ne!(answer.drives[i].statusword & sw::FAULT, 0, "drive {i}");
        assert_eq!(answer.drives[i].error_code, error_code::WATCHDOG);
    }
}

#[test]
fn power_loss_stops_the_drives_within_the_dead_man_timeout() {
    let mut sim = Sim::new(&config(), 0).expect("sim");
    let n = sim.drive_count();
    let timeout = 20 * MS;
    let mut cycle = 1;
    assert!(sim.power_command(&power_cmd(1, 0, timeout), 0));
    enable(&mut sim, &mut cycle);
    let mut v = request(cycle, n, cw::ENABLE_OPERATION, mode::CSV);
    for i in 0..n {
        v.drives[i].target_velocity =
            (0.2 * sim.drive(i).expect("drive").params().counts_per_unit) as i32;
    }
    // Refresh every 5 ms for 100 ms: moving.
    for _ in 0..100 {
        if cycle % 5 == 0 {
            sim.power_command(&power_cmd(1, cycle * MS, timeout), cycle * MS);
        }
        v.header.cycle = cycle;
        let (a, _) = sim.step(&v, cycle * MS);
        assert_eq!(a.flags, touchplan_ipc::ProcessDataIn::POWERED);
        cycle += 1;
    }
    assert!(sim.drive(1).expect("drive").velocity() > 0.1);
    let last_refresh = (cycle - 1) / 5 * 5;
    // Refreshes stop: within the timeout (+ one step) every drive is unpowered and still.
    let q_at_cut;
    loop {
        v.header.cycle = cycle;
        let (a, _) = sim.step(&v, cycle * MS);
        if a.flags == 0 {
            assert!(
                cycle * MS <= last_refresh * MS + timeout + MS,
                "cut too late"
            );
            for i in 0..n {
                assert_eq!(
                    a.drives[i].statusword & 0x007F,
                    0,
                    "not ready, voltage disabled"
                );
                assert_eq!(a.drives[i].velocity_actual, 0);
            }
            q_at_cut = *sim.joint_positions();
            break;
        }
        cycle += 1;
        assert!(cycle < 1000);
    }
    assert_eq!(
        sim.relay_state().reason,
        touchplan_ipc::RelayState::CUT_TIMEOUT
    );
    for _ in 0..50 {
        cycle += 1;
        sim.step(&v, cycle * MS);
    }
    assert_eq!(*sim.joint_positions(), q_at_cut, "brakes hold");
}

#[test]
fn drive_fault_via_sim_control() {
    let mut sim = Sim::new(&always_on(), 0).expect("sim");
    let mut cycle = 1;
    enable(&mut sim, &mut cycle);
    let c = SimControl {
        op: SimControl::DRIVE_FAULT,
        target: 3,
        ..Default::default()
    };
    sim.control(&c).expect("fault");
    assert!(
        sim.control(&SimControl {
            op: SimControl::DRIVE_FAULT,
            target: 99,
            ..Default::default()
        })
        .is_err()
    );
    let n = sim.drive_count();
    let (a, _) = sim.step(
        &request(cycle, n, cw::ENABLE_OPERATION, mode::CSV),
        cycle * MS,
    );
    assert_ne!(a.drives[3].statusword & sw::FAULT, 0);
    assert_eq!(a.drives[2].statusword & STATE_MASK, 0x0027);
    sim.control(&SimControl {
        op: SimControl::CLEAR_FAULTS,
        ..Default::default()
    })
    .expect("clear");
    cycle += 1;
    let (a, _) = sim.step(&request(cycle, n, cw::FAULT_RESET, mode::CSV), cycle * MS);
    assert_eq!(a.drives[3].statusword & STATE_MASK, 0x0040);
}

#[test]
fn encoder_agrees_with_the_ethercat_scaling() {
    let sim = Sim::new(&always_on(), 0).expect("sim");
    let drives = touchplan_drive::load_drives(
        std::path::Path::new(ROOT).join("config/ethercat/drives.toml"),
    )
    .expect("drive table");
    assert_eq!(drives.len(), sim.drive_count());
    for (i, cfg) in drives.iter().enumerate() {
        let scaling = cfg.scaling();
        let p = *sim.drive(i).expect("drive").params();
        for q in [-1.234_567f64, -0.1, 0.0, 0.000_37, 0.5, 0.987_654_3] {
            let q = q.clamp(p.lower, p.upper);
            let d = Drive::new(p, q, 1e-3);
            assert_eq!(
                d.inputs(true).position_actual,
                scaling.position_to_counts(q),
                "drive {i} q={q}"
            );
        }
    }
}
