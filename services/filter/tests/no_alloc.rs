//! `ContactFilter::step` (and the stages it is made of) allocate nothing.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use nalgebra::Vector3;
use touchplan_filter::{ContactFilter, ContactFilterConfig, FilterKind};

struct Counting;

thread_local! {
    // Per thread: the test harness's other threads allocate at will.
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    if ARMED.with(Cell::get) {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
    }
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

// SAFETY: forwards to the system allocator; only counts calls.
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
    ARMED.with(|a| a.set(true));
    let before = allocations();
    let v = std::hint::black_box(vec![1u8; 16]);
    let after = allocations();
    ARMED.with(|a| a.set(false));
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
        let before = allocations();
        ARMED.with(|a| a.set(true));
        let mut acc = 0.0;
        for i in 0..10_000 {
            let out = filter.step(std::hint::black_box(input(i)));
            acc += out.f_p.norm();
            if i == 5000 {
                filter.reset();
            }
        }
        ARMED.with(|a| a.set(false));
        let after = allocations();
        assert!(acc.is_finite());
        assert_eq!(after - before, 0, "{kind}: allocations in 10k steps");
    }
}
