//! The hot path (forward, point, jacobian and the per-cycle helpers) allocates nothing.

mod common;

use std::hint::black_box;

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use touchplan_runtime::alloc::CyclicAlloc;

// Counts every allocation request per thread (the test harness allocates on its own threads).
#[global_allocator]
static GLOBAL: CyclicAlloc = CyclicAlloc;

#[test]
fn hot_path_does_not_allocate() {
    let chain = common::default_model();
    let tip = chain.tip();
    let contact = chain.link("tactile_link4").expect("tactile_link4");
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let qs: Vec<_> = (0..64)
        .map(|_| common::random_q(&chain, &mut rng))
        .collect();
    let p = Vector3::new(0.0, 0.06, 0.0);

    let mut buf = touchplan_kinematics::LinkFrames::default();
    let mut step = |q| {
        chain.forward_into(q, &mut buf);
        let f = chain.forward(q);
        let r = buf.rotation(&contact);
        let jw = f.jacobian(&tip, &Vector3::zeros());
        let (rp, jp) = f.point_jacobian(&contact, &p);
        let iso = f.isometry(&contact);
        let qc = chain.clamp_to_limits(q);
        let s = chain.velocity_scale(q);
        let ok = chain.check(q).is_ok() && chain.within_limits(&qc, 1e-9);
        black_box((jw, rp, jp, iso, s, ok, r));
    };
    for q in &qs {
        step(q); // warm-up
    }
    let before = CyclicAlloc::thread_allocations();
    for i in 0..20_000 {
        step(&qs[i % qs.len()]);
    }
    let after = CyclicAlloc::thread_allocations();
    assert_eq!(
        after - before,
        0,
        "hot path allocated {} times",
        after - before
    );
    // the counter works
    let v = black_box(vec![1_u8; 3]);
    assert!(CyclicAlloc::thread_allocations() > after);
    drop(v);
}
