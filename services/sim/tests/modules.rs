//! Several tactile modules in one scene (the scene's `[[contacts]]`, Sec. IV-F): each module's
//! frames carry its own cover's load, COVER_FORCE and OBSTACLE address one module, and the
//! configuration refuses modules that would collide on the bus or sit on the wrong frame.

mod common;

use common::*;
use nalgebra::Vector3;
use std::path::Path;
use touchplan_ipc::{CanFrame, SimControl};
use touchplan_sim::drive::{cw, mode};
use touchplan_sim::{PowerMode, Sim, SimConfig};
use touchplan_tactile::{Decoder, RawFrame, WrenchEstimator};

fn two_modules() -> SimConfig {
    let mut c = SimConfig::load_with_base(
        Path::new(ROOT).join("config/experiments/elastic_band/two_contacts/sim.toml"),
        ROOT,
    )
    .expect("two-contact sim config");
    c.file.power.mode = PowerMode::AlwaysOn;
    c
}

fn raw(f: &CanFrame) -> RawFrame {
    RawFrame {
        extended: f.flags & CanFrame::EXTENDED != 0,
        ..RawFrame::data_frame(f.id, f.payload())
    }
}

#[test]
fn each_module_sends_its_own_covers_load() {
    let mut cfg = two_modules();
    cfg.scene.band.enabled = false;
    cfg.scene.contacts[0].band.enabled = false;
    let modules = cfg.modules();
    assert_eq!(modules.len(), 2);
    assert_ne!(
        modules[0].wire_format().ids(),
        modules[1].wire_format().ids()
    );
    let mut sim = Sim::new(&cfg, 1).expect("sim");
    assert_eq!(sim.module_count(), 2);
    // a different load on each cover
    let loads = [
        ([0.0, 3.0, -2.0], [0.05, 0.0, 0.05]),
        ([-1.0, 0.0, 4.0], [-0.03, 0.0, -0.05]),
    ];
    for (target, (f, p)) in loads.iter().enumerate() {
        sim.control(&SimControl {
            op: SimControl::COVER_FORCE,
            target: target as u32,
            value: [f[0], f[1], f[2], p[0], p[1], p[2]],
            ..Default::default()
        })
        .expect("cover force");
    }
    assert!(
        sim.control(&SimControl {
            op: SimControl::COVER_FORCE,
            target: 2,
            ..Default::default()
        })
        .is_err(),
        "no third module"
    );
    let mut decoders: Vec<Decoder> = modules
        .iter()
        .map(|m| Decoder::new(m.wire_format()))
        .collect();
    let mut last = [None, None];
    let n = sim.drive_count();
    for k in 0..40u64 {
        let (_, burst) = sim.step(
            &request(k + 10, n, cw::ENABLE_OPERATION, mode::CSV),
            (k + 10) * MS,
        );
        for f in burst.frames() {
            let i = modules
                .iter()
                .position(|m| m.wire_format().ids().contains(&f.id))
                .expect("a module's frame");
            if let Ok(Some(r)) = decoders[i].push(&raw(f)) {
                last[i] = Some(r);
            }
        }
    }
    for (i, m) in modules.iter().enumerate() {
        let r = last[i].expect("readings");
        // the module frame's orientation now (the robot holds still)
        let frames = sim.chain().forward(sim.joint_positions());
        let link = sim.chain().link(&m.config().frame).expect("frame");
        let orientation = frames.isometry(&link).rotation.to_rotation_matrix();
        assert!(sim.cover_load_of(i).is_some());
        let w = WrenchEstimator::new(m)
            .estimate(&r, &orientation)
            .expect("wrench");
        let want = Vector3::from(loads[i].0);
        assert!(
            (w.force - want).norm() < 0.1,
            "module {i}: {:?} vs {want:?}",
            w.force
        );
        assert_eq!(decoders[i].stats().dropped(), 0);
        let world = sim.cover_force_world(i);
        assert!((world - orientation * want).norm() < 1e-9);
    }
    assert_eq!(sim.cover_force_world(5), Vector3::zeros());
}

#[test]
fn obstacle_switches_one_band_or_all() {
    let cfg = two_modules();
    let mut sim = Sim::new(&cfg, 1).expect("sim");
    let off = |target: u32| SimControl {
        op: SimControl::OBSTACLE,
        target,
        value: [0.0; 6],
        ..Default::default()
    };
    sim.control(&off(1)).expect("band 2 out");
    let n = sim.drive_count();
    let mut cycle = 10;
    enable(&mut sim, &mut cycle);
    // still in the scene: band 1 (not touching at q0), band 2 out
    assert!(!sim.band_contact_of(1).expect("module 1").active);
    sim.control(&off(u32::MAX)).expect("every band out");
    sim.step(
        &request(cycle, n, cw::ENABLE_OPERATION, mode::CSV),
        cycle * MS,
    );
    assert!(!sim.band_contact_of(0).expect("module 0").active);
    assert!(sim.band_contact_of(2).is_none());
}

#[test]
fn modules_that_collide_or_sit_elsewhere_are_refused() {
    let dir = std::env::temp_dir().join(format!("tp-sim-modules-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let root = Path::new(ROOT);
    let scene = std::fs::read_to_string(
        root.join("config/experiments/elastic_band/two_contacts/scene.toml"),
    )
    .expect("scene");
    let sim =
        std::fs::read_to_string(root.join("config/experiments/elastic_band/two_contacts/sim.toml"))
            .expect("sim");
    let load = |scene_text: &str| {
        let sp = dir.join("scene.toml");
        std::fs::write(&sp, scene_text).expect("write");
        let simp = dir.join("sim.toml");
        std::fs::write(
            &simp,
            sim.replace(
                "config/experiments/elastic_band/two_contacts/scene.toml",
                &sp.display().to_string(),
            ),
        )
        .expect("write");
        SimConfig::load_with_base(&simp, ROOT)
            .map(|_| ())
            .map_err(|e| e.to_string())
    };
    load(&scene).expect("the committed scene loads");
    let e = load(&scene.replace("config/tactile/link6.toml", "config/tactile/link4.toml"))
        .expect_err("refused");
    assert!(e.contains("contacts[0].cover.link"), "{e}");
    let e = load(&scene.replace("link = \"tactile_link6\"", "link = \"tactile_link4\""))
        .expect_err("refused");
    assert!(
        e.contains("contacts[0].cover.link") && e.contains("scene.toml"),
        "{e}"
    );
    let e = load(&scene.replace("z_min = 0.3", "z_min = 2.0")).expect_err("refused");
    assert!(e.contains("contacts[0].band"), "{e}");
    // the link-4 module twice: the same CAN ids
    let mut twice = scene.replace("config/tactile/link6.toml", "config/tactile/link4.toml");
    twice = twice.replace("link = \"tactile_link6\"", "link = \"tactile_link4\"");
    let e = load(&twice).expect_err("refused");
    assert!(e.contains("CAN id"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
