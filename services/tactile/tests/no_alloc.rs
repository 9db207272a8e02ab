//! The per-reading path allocates nothing: decode of both frames, calibration, wrench,
//! staleness, tare accumulation, and the simulator's synthesis (counting global allocator).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use nalgebra::{Rotation3, Vector3};
use rand::SeedableRng;
use touchplan_tactile::{Decoder, Load, Module, SensorModel, Staleness, Tare, WrenchEstimator};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator, only counting calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
    let probe = ALLOCATIONS.load(Ordering::Relaxed);
    std::hint::black_box(vec![1u8; 16]);
    assert!(ALLOCATIONS.load(Ordering::Relaxed) > probe);

    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let mut acc = 0.0;
    for k in 100..20_100 {
        acc += step(k);
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    std::hint::black_box(acc);
    assert_eq!(after - before, 0, "allocations in 20,000 readings");
    assert_eq!(dec.stats().readings, 20_100);
}
