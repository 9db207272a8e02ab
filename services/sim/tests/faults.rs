//! Fault injection of the simulator: lost exchanges, encoder faults, and the drive guard that
//! counts what a drive would refuse.

mod common;

use common::*;
use touchplan_ipc::SimControl;
use touchplan_sim::Sim;
use touchplan_sim::drive::{State, cw, error_code, mode, sw};

fn control(sim: &mut Sim, op: u32, target: u32, v: f64) -> Result<(), touchplan_sim::SimError> {
    let mut c = SimControl {
        op,
        target,
        ..Default::default()
    };
    c.value[0] = v;
    sim.control(&c)
}

#[test]
fn a_short_exchange_stall_loses_answers_but_the_drives_keep_moving() {
    let mut sim = Sim::new(&always_on(), 0).expect("sim");
    let mut cycle = 1;
    enable(&mut sim, &mut cycle);
    let n = sim.drive_count();
    let mut v = request(cycle, n, cw::ENABLE_OPERATION, mode::CSV);
    let cpu = sim.drive(1).expect("drive").params().counts_per_unit;
    v.drives[1].target_velocity = (0.1 * cpu) as i32;
    for _ in 0..50 {
        v.header.cycle = cycle;
        assert!(sim.exchange(&v, cycle * MS).0.is_some());
        cycle += 1;
    }
    control(&mut sim, SimControl::EXCHANGE_STALL, 0, 20.0).expect("stall");
    let q0 = sim.drive(1).expect("drive").position();
    // The new requests (velocity 0) are lost: the drive holds the last one it got.
    v.drives[1].target_velocity = 0;
    for k in 0..20 {
        v.header.cycle = cycle;
        let (answer, _) = sim.exchange(&v, cycle * MS);
        assert!(answer.is_none(), "exchange {k} of the stall was answered");
        cycle += 1;
    }
    let moved = sim.drive(1).expect("drive").position() - q0;
    assert!(
        (moved - 0.1 * 0.020).abs() < 2e-4,
        "moved {moved} during the stall"
    );
    v.header.cycle = cycle;
    let (answer, _) = sim.exchange(&v, cycle * MS);
    let answer = answer.expect("answered again after the stall");
    assert_eq!(answer.header.cycle, cycle);
    // 20 ms is within the 100 ms watchdog: no fault.
    assert!((0..n).all(|i| sim.drive(i).expect("drive").state() == State::OperationEnabled));
    assert_eq!(sim.guard().lost, 20);
    assert_eq!(sim.guard().violations(), 0);
}

#[test]
fn a_stall_past_the_watchdog_faults_every_drive() {
    let mut sim = Sim::new(&always_on(), 0).expect("sim");
    let mut cycle = 1;
    enable(&mut sim, &mut cycle);
    let n = sim.drive_count();
    let v = request(cycle, n, cw::ENABLE_OPERATION, mode::CSV);
    control(&mut sim, SimControl::EXCHANGE_STALL, 0, 150.0).expect("stall");
    for _ in 0..150 {
        assert!(sim.exchange(&v, cycle * MS).0.is_none());
        cycle += 1;
    }
    let (answer, _) = sim.exchange(&v, cycle * MS);
    let answer = answer.expect("answered after the stall");
    for i in 0..n {
        assert_ne!(answer.drives[i].statusword & sw::FAULT, 0, "drive {i}");
        assert_eq!(answer.drives[i].error_code, error_code::WATCHDOG);
    }
}

#[test]
fn bad_stall_and_encoder_commands_change_nothing() {
    let mut sim = Sim::new(&always_on(), 0).expect("sim");
    for v in [0.0, -1.0, 0.5, f64::NAN, f64::INFINITY, 1e9] {
        assert!(
            control(&mut sim, SimControl::EXCHANGE_STALL, 0, v).is_err(),
            "{v}"
        );
    }
    assert!(control(&mut sim, SimControl::ENCODER_OFFSET, 0, f64::NAN).is_err());
    assert!(control(&mut sim, SimControl::ENCODER_OFFSET, 99, 1.0).is_err());
    let n = sim.drive_count();
    let (a, _) = sim.exchange(&request(1, n, 0, mode::CSV), MS);
    assert!(a.is_some(), "a refused stall was applied");
}

#[test]
fn an_encoder_offset_moves_the_reported_position_only() {
    let mut sim = Sim::new(&always_on(), 0).expect("sim");
    let mut cycle = 1;
    enable(&mut sim, &mut cycle);
    let n = sim.drive_count();
    let v = request(cycle, n, cw::ENABLE_OPERATION, mode::CSV);
    let (before, _) = sim.step(&v, cycle * MS);
    let p = *sim.drive(2).expect("drive").params();
    let q = sim.drive(2).expect("drive").position();
    let beyond = p.upper + 0.3 - q;
    control(&mut sim, SimControl::ENCODER_OFFSET, 2, beyond).expect("offset");
    cycle += 1;
    let (after, _) = sim.step(&v, cycle * MS);
    let reported = p.position_of(f64::from(after.drives[2].position_actual));
    assert!(
        (reported - (p.upper + 0.3)).abs() < 2.0 / p.counts_per_unit,
        "{reported}"
    );
    assert_eq!(
        sim.drive(2).expect("drive").position(),
        q,
        "the joint moved"
    );
    assert_eq!(
        after.drives[1].position_actual,
        before.drives[1].position_actual
    );
    control(&mut sim, SimControl::CLEAR_FAULTS, 0, 0.0).expect("clear");
    cycle += 1;
    let (cleared, _) = sim.step(&v, cycle * MS);
    assert_eq!(
        cleared.drives[2].position_actual,
        before.drives[2].position_actual
    );
}

#[test]
fn the_guard_counts_what_a_drive_would_refuse() {
    let mut sim = Sim::new(&always_on(), 0).expect("sim");
    let mut cycle = 1;
    enable(&mut sim, &mut cycle);
    let n = sim.drive_count();
    let p = *sim.drive(0).expect("drive").params();
    assert_eq!(sim.guard().count as usize, n);
    assert_eq!(sim.guard().max_velocity[0], p.max_velocity);
    // At the limit: fine.
    let mut v = request(cycle, n, cw::ENABLE_OPERATION, mode::CSV);
    v.drives[0].target_velocity = (p.max_velocity * p.counts_per_unit).round() as i32;
    sim.step(&v, cycle * MS);
    assert_eq!(sim.guard().violations(), 0);
    assert!((sim.guard().peak_velocity[0] - p.max_velocity).abs() < 2.0 / p.counts_per_unit);
    // 1 % beyond: counted (the drive clamps it, the guard still says it was sent).
    cycle += 1;
    v.header.cycle = cycle;
    v.drives[0].target_velocity = (1.01 * p.max_velocity * p.counts_per_unit) as i32;
    sim.step(&v, cycle * MS);
    assert_eq!(sim.guard().over_velocity, 1);
    // CSP: a target outside the range and a jump.
    let mut c = request(cycle, n, cw::ENABLE_OPERATION, mode::CSP);
    let here = sim.drive(0).expect("drive").position();
    c.drives[0].target_position = p.counts_of(here).round() as i32;
    for _ in 0..3 {
        cycle += 1;
        c.header.cycle = cycle;
        sim.step(&c, cycle * MS);
    }
    assert_eq!(sim.guard().position_jumps, 0);
    assert_eq!(sim.guard().outside_range, 0);
    cycle += 1;
    c.header.cycle = cycle;
    c.drives[0].target_position = p.counts_of(p.upper + 0.5).round() as i32;
    sim.step(&c, cycle * MS);
    assert_eq!(sim.guard().outside_range, 1);
    assert_eq!(sim.guard().position_jumps, 1);
    assert_eq!(sim.guard().violations(), 3);
}
