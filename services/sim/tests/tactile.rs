//! The module's frames decode to the synthesized forces, and the tactile equations recover the
//! applied COVER_FORCE; the band's force is c_p times its deflection.

mod common;

use common::*;
use nalgebra::Vector3;
use touchplan_ipc::{CanFrame, SimControl};
use touchplan_sim::Sim;
use touchplan_sim::drive::{cw, mode};
use touchplan_tactile::{Decoder, RawFrame, Reading, WrenchEstimator};

fn raw(f: &CanFrame) -> RawFrame {
    RawFrame {
        extended: f.flags & CanFrame::EXTENDED != 0,
        remote: f.flags & CanFrame::RTR != 0,
        error: f.flags & CanFrame::ERROR != 0,
        fd: f.flags & CanFrame::FD != 0,
        ..RawFrame::data_frame(f.id, f.payload())
    }
}

/// Runs `steps` exchanges holding still; returns every complete reading.
fn readings(sim: &mut Sim, decoder: &mut Decoder, steps: u64) -> Vec<Reading> {
    let n = sim.drive_count();
    let mut out = Vec::new();
    for k in 0..steps {
        let (_, frames) = sim.step(
            &request(k + 10, n, cw::ENABLE_OPERATION, mode::CSV),
            (k + 10) * MS,
        );
        for f in frames.frames() {
            if let Ok(Some(r)) = decoder.push(&raw(f)) {
                out.push(r);
            }
        }
    }
    out
}

#[test]
fn frames_decode_and_recover_the_cover_force() {
    let mut cfg = always_on();
    cfg.scene.band.enabled = false;
    let module = cfg.module.clone();
    let mut sim = Sim::new(&cfg, 3).expect("sim");
    let force = [1.5, -3.0, 2.0];
    let point = [0.05, 0.0, 0.05];
    sim.control(&SimControl {
        op: SimControl::COVER_FORCE,
        value: [force[0], force[1], force[2], point[0], point[1], point[2]],
        ..Default::default()
    })
    .expect("cover force");
    let mut decoder = Decoder::new(module.wire_format());
    let estimator = WrenchEstimator::new(&module);
    let rs = readings(&mut sim, &mut decoder, 400);
    assert_eq!(rs.len(), 100, "one reading per 4 exchanges");
    assert_eq!(decoder.stats().dropped(), 0);
    let orientation = *sim.module_orientation();
    let mut mean = Vector3::zeros();
    let mut mean_torque = Vector3::zeros();
    for (i, r) in rs.iter().enumerate() {
        assert_eq!(usize::from(r.counter), i % 256);
        let w = estimator.estimate(r, &orientation).expect("wrench");
        // Noise 0.01 N per sensor, quantization 1/180 N: within 0.1 N per reading.
        assert!(
            (w.force - Vector3::from(force)).norm() < 0.1,
            "{:?}",
            w.force
        );
        mean += w.force;
        mean_torque += w.torque;
    }
    mean /= rs.len() as f64;
    mean_torque /= rs.len() as f64;
    assert!((mean - Vector3::from(force)).norm() < 0.02, "{mean:?}");
    let torque = Vector3::from(point).cross(&Vector3::from(force));
    assert!(
        (mean_torque - torque).norm() < 0.005,
        "{mean_torque:?} vs {torque:?}"
    );

    // Decoded counts = the sensor model's forces: calibrate and compare with the ideal.
    let model = touchplan_tactile::SensorModel::new(&module);
    let ideal = model
        .sensor_forces(sim.cover_load(), &orientation)
        .expect("forces")
        .forces;
    let cal = estimator.calibrate(&rs[0].counts);
    for i in 0..8 {
        assert!(
            (cal[i] - ideal[i]).abs() < 0.06,
            "sensor {i}: {} vs {}",
            cal[i],
            ideal[i]
        );
    }
}

#[test]
fn can_faults_drop_corrupt_stall() {
    let mut cfg = always_on();
    cfg.scene.band.enabled = false;
    let module = cfg.module.clone();
    let mut sim = Sim::new(&cfg, 5).expect("sim");
    let mut decoder = Decoder::new(module.wire_format());
    sim.control(&SimControl {
        op: SimControl::CAN_CORRUPT,
        value: [0.2, 0.0, 0.0, 0.0, 0.0, 0.0],
        ..Default::default()
    })
    .expect("corrupt");
    sim.control(&SimControl {
        op: SimControl::CAN_DROP,
        value: [0.2, 0.0, 0.0, 0.0, 0.0, 0.0],
        ..Default::default()
    })
    .expect("drop");
    let good = readings(&mut sim, &mut decoder, 4000).len();
    let st = *sim.can_stats();
    assert!(st.dropped > 100 && st.corrupted > 100, "{st:?}");
    assert!(good < 900 && good > 300, "{good}");
    assert!(decoder.stats().dropped() > 0);
    sim.control(&SimControl {
        op: SimControl::CAN_STALL,
        value: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ..Default::default()
    })
    .expect("stall");
    assert!(readings(&mut sim, &mut decoder, 100).is_empty());
    sim.control(&SimControl {
        op: SimControl::CLEAR_FAULTS,
        ..Default::default()
    })
    .expect("clear");
    assert_eq!(readings(&mut sim, &mut decoder, 400).len(), 100);
    assert!(
        sim.control(&SimControl {
            op: SimControl::CAN_DROP,
            value: [f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0],
            ..Default::default()
        })
        .is_err()
    );
    assert!(
        sim.control(&SimControl {
            op: 99,
            ..Default::default()
        })
        .is_err()
    );
}

#[test]
fn band_force_is_cp_times_deflection_on_the_robot() {
    // Place the band just inside the cover at the start pose: contact from the first step.
    let mut cfg = always_on();
    let sim0 = Sim::new(
        &{
            let mut c = cfg.clone();
            c.scene.band.enabled = false;
            c
        },
        0,
    )
    .expect("sim");
    let frames = sim0.chain().forward(sim0.joint_positions());
    let cover = sim0.chain().link("tactile_link4").expect("link");
    let pose = frames.isometry(&cover);
    let o = pose.translation.vector;
    let axis = pose.rotation * Vector3::x();
    // Horizontal unit perpendicular to the axis.
    let side = Vector3::new(-axis.y, axis.x, 0.0).normalize();
    let gap = 0.03; // band 3 cm from the axis: 2 cm deflection
    let b = o + side * gap;
    cfg.scene.band.position = [b.x, b.y];
    cfg.scene.band.z_min = o.z - 0.5;
    cfg.scene.band.z_max = o.z + 0.5;
    let sim = Sim::new(&cfg, 0).expect("sim");
    let c = sim.band_contact();
    assert!(c.active);
    let f = sim.contact_force();
    assert!((f.norm() - 60.0 * c.deflection).abs() < 1e-9);
    assert!(f.z.abs() < 1e-12, "horizontal");
    assert!(f.dot(&side) < 0.0, "pushes the cover away from the band");
    assert!(
        (c.deflection - (cfg.scene.cover.radius_m - gap)).abs() < 1e-9,
        "{}",
        c.deflection
    );
    // The module frame force is the world force rotated.
    assert!((pose.rotation * c.force_module - f).norm() < 1e-12);
}
