//! Same seed + same requests = the same bits; another seed = other sensor noise.

mod common;

use common::*;
use touchplan_ipc::{CanFrame, ProcessDataOut};
use touchplan_sim::Sim;
use touchplan_sim::drive::{cw, mode};

/// A scripted run: enable, then a velocity profile on every joint. Returns the joint
/// trajectory (bits), the answers (bytes) and the CAN frames (bytes).
fn run(seed: u64) -> (Vec<u64>, Vec<i32>, Vec<u8>) {
    let mut cfg = always_on();
    cfg.file.faults.can_drop = 0.05;
    cfg.file.faults.can_corrupt = 0.05;
    let mut sim = Sim::new(&cfg, seed).expect("sim");
    let n = sim.drive_count();
    let mut cycle = 1;
    enable(&mut sim, &mut cycle);
    let mut traj = Vec::new();
    let mut answers = Vec::new();
    let mut can = Vec::new();
    for k in 0..2000u64 {
        let mut out: ProcessDataOut = request(cycle, n, cw::ENABLE_OPERATION, mode::CSV);
        for i in 0..n {
            let cpu = sim.drive(i).expect("drive").params().counts_per_unit;
            let v = 0.3 * ((k as f64) * 0.003 + i as f64).sin();
            out.drives[i].target_velocity = (v * cpu) as i32;
        }
        let (a, frames) = sim.step(&out, cycle * MS);
        traj.extend(sim.joint_positions().iter().map(|q| q.to_bits()));
        for d in &a.drives[..n] {
            answers.extend([
                i32::from(d.statusword),
                d.position_actual,
                d.velocity_actual,
            ]);
        }
        for f in frames.frames() {
            can.extend(frame_bytes(f));
        }
        cycle += 1;
    }
    (traj, answers, can)
}

fn frame_bytes(f: &CanFrame) -> Vec<u8> {
    let mut v = f.id.to_le_bytes().to_vec();
    v.push(f.flags);
    v.push(f.len);
    v.extend_from_slice(&f.data);
    v
}

#[test]
fn same_seed_same_bits() {
    let a = run(42);
    let b = run(42);
    assert_eq!(a.0, b.0, "joint trajectories");
    assert_eq!(a.1, b.1, "process data");
    assert_eq!(a.2, b.2, "CAN frames");
    assert!(a.2.len() > 400 * 74, "frames were sent");
}

#[test]
fn another_seed_other_noise() {
    let a = run(42);
    let c = run(43);
    assert_eq!(a.0, c.0, "the physics does not depend on the seed");
    assert_ne!(a.2, c.2, "sensor noise / CAN faults differ");
}
