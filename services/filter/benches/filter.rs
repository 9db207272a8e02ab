//! One `ContactFilter` step: order-8 Butterworth on three components, the direction filter and
//! the threshold (eq. 35). Goal: median under 200 ns.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use touchplan_filter::{
    ContactFilter, ContactFilterConfig, DirectionFilter, SosFilter, VectorFilter, threshold,
};

fn inputs() -> Vec<Vector3<f64>> {
    // A contact force that turns slowly, with noise-like ripple: the direction filter works.
    (0..4096)
        .map(|i| {
            let t = i as f64 * 1e-3;
            Vector3::new(
                6.0 * (2.0 * t).cos() + 0.3 * (91.0 * t).sin(),
                6.0 * (2.0 * t).sin() + 0.3 * (57.0 * t).cos(),
                2.0 + 0.3 * (73.0 * t).sin(),
            )
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let xs = inputs();
    let config = ContactFilterConfig::default();

    let mut filter = ContactFilter::new(&config).expect("default config is valid");
    let mut i = 0;
    c.bench_function("contact_filter_step", |b| {
        b.iter(|| {
            i = (i + 1) & 4095;
            black_box(filter.step(black_box(xs[i])))
        })
    });

    let mut lowpass = VectorFilter::new(config.spec().design().expect("valid"));
    let mut j = 0;
    c.bench_function("vector_filter_step_butter8", |b| {
        b.iter(|| {
            j = (j + 1) & 4095;
            black_box(lowpass.step(black_box(xs[j])))
        })
    });

    let lowpassed: Vec<Vector3<f64>> = {
        let mut f = VectorFilter::new(config.spec().design().expect("valid"));
        xs.iter().map(|x| f.step(*x)).collect()
    };
    let mut direction =
        DirectionFilter::new(config.omega_max_rad_s, config.sample_rate_hz).expect("valid");
    let mut m = 0;
    c.bench_function("direction_filter_step", |b| {
        b.iter(|| {
            m = (m + 1) & 4095;
            black_box(direction.step(black_box(lowpassed[m])))
        })
    });
    let mut t = 0;
    c.bench_function("threshold", |b| {
        b.iter(|| {
            t = (t + 1) & 4095;
            black_box(threshold(black_box(lowpassed[t]), black_box(2.0)))
        })
    });

    let mut scalar = SosFilter::new(config.spec().design().expect("valid"));
    let mut k = 0;
    c.bench_function("sos_filter_step_butter8", |b| {
        b.iter(|| {
            k = (k + 1) & 4095;
            black_box(scalar.step(black_box(xs[k].x)))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
