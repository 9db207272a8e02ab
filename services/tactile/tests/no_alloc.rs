//! The per-reading path allocates nothing: decode of both frames, calibration, wrench,
//! staleness, tare accumulation, and the simulator's synthesis (counting global allocator).

use std::time::Duration;

use nalgebra::{Rotation3, Vector3};
use rand::SeedableRng;
use touchplan_runtime::alloc::CyclicAlloc;
use touchplan_tactile::{Decoder, Load, Module, SensorModel, Staleness, Tare, WrenchEstimator};

// Counts every allocation request of the test's own thread.
#[global_allocator]
static GLOBAL: CyclicAlloc = CyclicAlloc;

#[test]
fn decode_and_wrench_allocate_nothing() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/tactile/link4.toml"
    );
    let module = Module::load(path.as_ref()).expect("valid module");
    let wire = module.wire_format();
    let model = SensorModel::new(&module);
    let est = WrenchEstimator::new(&module);
    let mut dec = Decoder::new(wire);
    let mut stale = Staleness::new(module.max_age());
    let mut tare = Tare::new(1_000_000);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let rot = Rotation3::from_euler_angles(0.3, 0.2, -0.5);

    let mut step = |k: u32| -> f64 {
        let load = Load::force_at(
            Vector3::new(0.0, 1.0, -2.0 - f64::from(k % 7)),
            Vector3::new(0.02, 0.05, 0.0),
        );
        let reading = model
            .synthesize(&load, &rot, k as u8, &mut rng)
            .expect("finite");
        let frames = wire.encode_reading(&reading).expect("12-bit");
        let mut out = 0.0;
        for f in &frames {
            if let Ok(Some(r)) = dec.push(f) {
                let w = est.estimate(&r, &rot).expect("finite");
                stale.update(Duration::from_micros(u64::from(k) * 4000));
                let _ = tare.push(&est, &r, &rot).expect("finite");
                out += w.force.norm() + w.line_point.map_or(0.0, |p| p.norm());
            }
        }
        out += f64::from(u8::from(
            stale.is_stale(Duration::from_micros(u64::from(k) * 4000 + 1)),
        ));
        out
    };
    for k in 0..100 {
        std::hint::black_box(step(k));
    }
    // The counter sees allocations (so the zero below means something).
    let probe = CyclicAlloc::thread_allocations();
    std::hint::black_box(vec![1u8; 16]);
    assert!(CyclicAlloc::thread_allocations() > probe);

    let before = CyclicAlloc::thread_allocations();
    let mut acc = 0.0;
    for k in 100..20_100 {
        acc += step(k);
    }
    let after = CyclicAlloc::thread_allocations();
    std::hint::black_box(acc);
    assert_eq!(after - before, 0, "allocations in 20,000 readings");
    assert_eq!(dec.stats().readings, 20_100);
}
