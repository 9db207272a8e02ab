//! Hot-path cost on the default model: forward kinematics + tip Jacobian + one link-4 point
//! Jacobian (what the planner does per 1 ms cycle).

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use touchplan_kinematics::{Chain, JointVector};

fn model() -> Chain {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/robot/crops9.urdf");
    Chain::from_urdf_file(&path, "base_link", "tool0").expect("default model loads")
}

fn bench(c: &mut Criterion) {
    let chain = model();
    let tip = chain.tip();
    let link4 = chain.link("tactile_link4").expect("tactile_link4 exists");
    let mut q = JointVector::zeros();
    for (i, v) in [0.4, 0.3, 0.5, 1.2, 0.2, -0.6, 0.3, 0.5, -0.2]
        .iter()
        .enumerate()
    {
        q[i] = *v;
    }
    let p = Vector3::new(0.0, 0.06, 0.0);

    c.bench_function("forward", |b| b.iter(|| chain.forward(black_box(&q))));
    c.bench_function("forward+tip_jacobian+link4_jacobian", |b| {
        b.iter(|| {
            let f = chain.forward(black_box(&q));
            let jw = f.jacobian(&tip, &Vector3::zeros());
            let jp = f.jacobian(&link4, black_box(&p));
            (jw, jp)
        })
    });
    let f = chain.forward(&q);
    c.bench_function("tip_jacobian_only", |b| {
        b.iter(|| black_box(&f).jacobian(&tip, &Vector3::zeros()))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
