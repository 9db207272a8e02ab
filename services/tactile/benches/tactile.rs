//! Per-reading cost: decode of the two frames + wrench (eqs. (1)-(5)); goal < 200 ns median.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Rotation3, Vector3};
use rand::SeedableRng;
use touchplan_tactile::{Decoder, Load, Module, SensorModel, WrenchEstimator};

fn bench(c: &mut Criterion) {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/tactile/link4.toml"
    );
    let module = Module::load(path.as_ref()).expect("valid module");
    let wire = module.wire_format();
    let model = SensorModel::new(&module);
    let est = WrenchEstimator::new(&module);
    let rot = Rotation3::from_euler_angles(0.3, 0.2, -0.5);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let load = Load::force_at(Vector3::new(0.0, 1.0, -3.0), Vector3::new(0.02, 0.05, 0.0));
    // 256 readings with consecutive counters, so the decoder sees a normal stream.
    let frames: Vec<_> = (0..=255u8)
        .map(|k| {
            let r = model.synthesize(&load, &rot, k, &mut rng).expect("finite");
            wire.encode_reading(&r).expect("12-bit")
        })
        .collect();

    let mut dec = Decoder::new(wire);
    let mut k = 0usize;
    c.bench_function("decode 2 frames + wrench", |b| {
        b.iter(|| {
            let [a, bf] = &frames[k & 0xFF];
            k += 1;
            let _ = dec.push(black_box(a));
            let r = dec.push(black_box(bf)).expect("good").expect("complete");
            est.estimate(&r, black_box(&rot)).expect("finite")
        })
    });

    let mut dec = Decoder::new(wire);
    let mut k = 0usize;
    c.bench_function("decode 2 frames", |b| {
        b.iter(|| {
            let [a, bf] = &frames[k & 0xFF];
            k += 1;
            let _ = dec.push(black_box(a));
            dec.push(black_box(bf)).expect("good").expect("complete")
        })
    });

    let reading = model.synthesize(&load, &rot, 0, &mut rng).expect("finite");
    c.bench_function("wrench from counts", |b| {
        b.iter(|| {
            est.estimate(black_box(&reading), black_box(&rot))
                .expect("finite")
        })
    });

    c.bench_function("sim: synthesize + encode", |b| {
        b.iter(|| {
            let r = model
                .synthesize(black_box(&load), &rot, 0, &mut rng)
                .expect("finite");
            wire.encode_reading(&r).expect("12-bit")
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
