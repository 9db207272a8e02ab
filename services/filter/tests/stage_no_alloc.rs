//! The filter stage's cycle (`CycleStep::step` of `ContactStage`: hold + 1 kHz filter step per
//! module + message) allocates nothing.

use touchplan_filter::ContactFilterConfig;
use touchplan_filter::stage::{ContactStage, FilterInputs, FilterOutputs};
use touchplan_ipc::TactileSample;
use touchplan_runtime::alloc::CyclicAlloc;
use touchplan_runtime::cycle::{CycleStep, CycleTime};

#[global_allocator]
static GLOBAL: CyclicAlloc = CyclicAlloc;

#[test]
fn a_filter_cycle_allocates_nothing() {
    let mut st = ContactStage::new(&ContactFilterConfig::default(), 4, 12_000_000).expect("stage");
    let mut inputs = FilterInputs::default();
    let mut out = FilterOutputs::default();
    let mut run = |k: u64, st: &mut ContactStage| {
        inputs.joint_state.header.cycle = k;
        inputs.samples = Default::default();
        let now = k * 1_000_000;
        if k.is_multiple_of(4) {
            for m in 0..4 {
                let mut s = TactileSample {
                    module: m,
                    flags: TactileSample::VALID,
                    force_world: [(k % 7) as f64, 3.0 + m as f64, -1.0],
                    ..Default::default()
                };
                s.header.t_produced_ns = now;
                inputs.put(&s);
            }
        }
        st.step(CycleTime::new(k, now), &inputs, &mut out);
        assert_eq!(out.contact_force.header.cycle, k);
        assert!(!out.any_stale);
    };
    for k in 0..1000 {
        run(k, &mut st);
    }
    let before = CyclicAlloc::thread_system_allocations();
    for k in 1000..11_000 {
        run(k, &mut st);
    }
    assert_eq!(CyclicAlloc::thread_system_allocations() - before, 0);
}
