//! Hot-path cost on the default model: forward kinematics + tip Jacobian + one link-4 point
//! Jacobian (what the planner does per 1 ms cycle), with 8 libm `sin_cos` calls as a peer
//! measured in the same run (a 9-DOF pass with 8 revolute joints cannot avoid them).

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use touchplan_kinematics::{Chain, JointVector, LinkFrames};

fn model() -> Chain {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/robot/crops9.urdf");
    Chain::from_urdf_file(&path, "base_link", "tool0").expect("default model loads")
}

fn bench(c: &mut Criterion) {
    let chain = model();
    let tip = chain.tip();
    let link4 = chain.link("link4").expect("link4 exists");
    let mut q = JointVector::zeros();
    for (i, v) in [0.4, 0.3, 0.5, 1.2, 0.2, -0.6, 0.3, 0.5, -0.2]
        .iter()
        .enumerate()
    {
        q[i] = *v;
    }
    let centre = Vector3::new(0.175, 0.0, 0.0); // centre of link 4 = tactile_link4

    c.bench_function("forward", |b| {
        b.iter(|| {
            let f = chain.forward(black_box(&q));
            black_box(&f);
        })
    });
    let mut frames = LinkFrames::default();
    c.bench_function("forward_into", |b| {
        b.iter(|| {
            chain.forward_into(black_box(&q), &mut frames);
            black_box(&frames);
        })
    });
    c.bench_function("forward+tip_jacobian+link4_jacobian", |b| {
        b.iter(|| {
            let f = chain.forward(black_box(&q));
            let jw = f.jacobian(&tip, &Vector3::zeros());
            let jp = f.jacobian(&link4, black_box(&centre));
            black_box(&jw);
            black_box(&jp);
        })
    });
    c.bench_function("forward_into+tip_jacobian+link4_jacobian", |b| {
        b.iter(|| {
            chain.forward_into(black_box(&q), &mut frames);
            let jw = frames.jacobian(&tip, &Vector3::zeros());
            let jp = frames.jacobian(&link4, black_box(&centre));
            black_box(&jw);
            black_box(&jp);
        })
    });
    chain.forward_into(&q, &mut frames);
    c.bench_function("tip_jacobian", |b| {
        b.iter(|| {
            let jw = black_box(&frames).jacobian(&tip, &Vector3::zeros());
            black_box(&jw);
        })
    });
    c.bench_function("reference_8_sin_cos", |b| {
        b.iter(|| {
            let q = black_box(&q);
            let mut acc = 0.0;
            for i in 1..9 {
                let (s, c) = q[i].sin_cos();
                acc += s * c;
            }
            acc
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
