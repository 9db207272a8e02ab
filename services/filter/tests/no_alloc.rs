//! `ContactFilter::step` (and the stages it is made of) allocate nothing.

use nalgebra::Vector3;
use touchplan_filter::{ContactFilter, ContactFilterConfig, FilterKind};
use touchplan_runtime::alloc::CyclicAlloc;

// Counts per thread: the test harness's other threads allocate at will.
#[global_allocator]
static GLOBAL: CyclicAlloc = CyclicAlloc;

fn input(i: usize) -> Vector3<f64> {
    let t = i as f64 * 1e-3;
    // Contact on and off, turning direction, the odd NaN.
    if i.is_multiple_of(997) {
        return Vector3::new(f64::NAN, 0.0, 0.0);
    }
    let on = if (i / 1500) % 2 == 1 { 8.0 } else { 0.0 };
    Vector3::new(
        on * (3.0 * t).cos(),
        on * (3.0 * t).sin(),
        1.0 + (40.0 * t).sin(),
    )
}

#[test]
fn the_counter_counts() {
    let before = CyclicAlloc::thread_allocations();
    let v = std::hint::black_box(vec![1u8; 16]);
    let after = CyclicAlloc::thread_allocations();
    drop(v);
    assert!(after > before);
}

#[test]
fn contact_filter_step_does_not_allocate() {
    for kind in [FilterKind::Butterworth, FilterKind::Bessel] {
        let config = ContactFilterConfig {
            kind,
            ..Default::default()
        };
        let mut filter = ContactFilter::new(&config).expect("valid config");
        for i in 0..100 {
            std::hint::black_box(filter.step(input(i)));
        }
        let before = CyclicAlloc::thread_allocations();
        let mut acc = 0.0;
        for i in 0..10_000 {
            let out = filter.step(std::hint::black_box(input(i)));
            acc += out.f_p.norm();
            if i == 5000 {
                filter.reset();
            }
        }
        let after = CyclicAlloc::thread_allocations();
        assert!(acc.is_finite());
        assert_eq!(after - before, 0, "{kind}: allocations in 10k steps");
    }
}
