//! The tactile stage's step (`touchplan_tactile::stage::TactileStage`: decode, wrench with the
//! orientation from the joint state, the staleness check) allocates nothing (counting
//! allocator).

use nalgebra::{Rotation3, Vector3};
use rand::SeedableRng;
use std::path::Path;
use touchplan_ipc::{JointState, TactileSample};
use touchplan_kinematics::Chain;
use touchplan_runtime::alloc::CyclicAlloc;
use touchplan_runtime::cycle::{CycleStep, CycleTime};
use touchplan_tactile::stage::{TactileInputs, TactileOutputs, TactileStage};
use touchplan_tactile::{Load, Module, SensorModel};

#[global_allocator]
static GLOBAL: CyclicAlloc = CyclicAlloc;

#[test]
fn a_tactile_stage_step_allocates_nothing() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let module = Module::load(&root.join("config/tactile/link4.toml")).expect("module");
    let chain = Chain::from_urdf_file(&root.join("config/robot/crops9.urdf"), "base_link", "tool0")
        .expect("model");
    let link = chain.link(&module.config().frame).expect("frame");
    let q = chain.mid_configuration();
    let mut stage = TactileStage::new(&module, 0, chain, link, 20_000_000, 0);
    let model = SensorModel::new(&module);
    let wire = module.wire_format();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut js = JointState {
        count: 9,
        ..Default::default()
    };
    for i in 0..9 {
        js.position[i] = q[i];
    }
    let mut inputs = TactileInputs::default();
    let mut out = TactileOutputs::default();
    let mut samples = 0usize;
    let mut stale = 0usize;
    let mut run = |k: u64, stage: &mut TactileStage| {
        let now = CycleTime::of_cycle(k, 1_000_000);
        js.header.cycle = k;
        js.header.t_produced_ns = now.t_ns;
        inputs.joint_state = Some(js);
        // a reading every 4 ms, none for 30 ms every 500 ms (stale, then fresh again)
        if k.is_multiple_of(4) && k % 500 > 30 {
            let load = Load::force_at(
                Vector3::new(0.0, -1.0 - (k % 7) as f64, 0.5),
                Vector3::new(0.03, 0.05, 0.0),
            );
            let reading = model
                .synthesize(&load, &Rotation3::identity(), (k / 4) as u8, &mut rng)
                .expect("reading");
            for f in wire.encode_reading(&reading).expect("frames") {
                inputs.frame = Some(f);
                stage.step(now, &inputs, &mut out);
                inputs.joint_state = None;
                if let Some(s) = out.sample {
                    assert_ne!(s.flags & TactileSample::GRAVITY_COMPENSATED, 0);
                    samples += 1;
                }
            }
        }
        inputs.frame = None;
        stage.step(now, &inputs, &mut out);
        stale += usize::from(out.stale.is_some());
    };
    for k in 1..200 {
        run(k, &mut stage);
    }
    let probe = CyclicAlloc::thread_allocations();
    std::hint::black_box(vec![1u8; 16]);
    assert!(CyclicAlloc::thread_allocations() > probe);

    let before = CyclicAlloc::thread_allocations();
    for k in 200..10_200 {
        run(k, &mut stage);
    }
    let after = CyclicAlloc::thread_allocations();
    assert_eq!(after - before, 0, "allocations in 10,000 cycles");
    assert!(samples > 2000, "readings became samples ({samples})");
    assert!(stale >= 20, "the stale path ran ({stale})");
}
