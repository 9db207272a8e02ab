//! The hot path (forward, point, jacobian and the per-cycle helpers) allocates nothing.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::hint::black_box;
use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Count only on the thread under test (the test harness allocates on its own threads).
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if COUNTING.try_with(Cell::get).unwrap_or(false) {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
    COUNTING.with(|c| c.set(true));
    let before = ALLOCS.load(Ordering::SeqCst);
    for i in 0..20_000 {
        step(&qs[i % qs.len()]);
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    assert_eq!(
        after - before,
        0,
        "hot path allocated {} times",
        after - before
    );
    // the counter works
    let v = black_box(vec![1_u8; 3]);
    assert!(ALLOCS.load(Ordering::SeqCst) > after);
    drop(v);
    COUNTING.with(|c| c.set(false));
}
