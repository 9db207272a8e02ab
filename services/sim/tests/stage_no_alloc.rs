//! The sim stage's step (`touchplan_sim::stage::SimStage`: power commands, relay, exchange,
//! guard, idle check, relay publishing) allocates nothing (counting allocator).

mod common;

use common::*;
use touchplan_ipc::{PowerCommand, ProcessDataOut};
use touchplan_runtime::alloc::CyclicAlloc;
use touchplan_runtime::cycle::{CycleStep, CycleTime};
use touchplan_sim::Sim;
use touchplan_sim::stage::{SimInputs, SimOutputs, SimStage};

#[global_allocator]
static ALLOC: CyclicAlloc = CyclicAlloc;

#[test]
fn sim_stage_steps_allocate_nothing() {
    let cfg = touchplan_sim::SimConfig::load_with_base(
        std::path::Path::new(ROOT).join("config/sim/default.toml"),
        ROOT,
    )
    .expect("config");
    let mut stage = SimStage::new(Sim::new(&cfg, 3).expect("sim"), 100_000_000);
    let mut inputs = SimInputs::default();
    let mut out = SimOutputs::default();
    let (mut answers, mut frames, mut relays) = (0usize, 0usize, 0usize);
    let mut run = |k: u64, stage: &mut SimStage| {
        let now = CycleTime::of_cycle(k, 1_000_000);
        inputs.clear_commands();
        // the supervisor's dead-man refresh every 10 ms
        if k % 10 == 1 {
            let mut p = PowerCommand {
                energize: 1,
                timeout_ns: 50_000_000,
                ..Default::default()
            };
            p.header.t_produced_ns = now.t_ns;
            inputs.push_power(&p);
        }
        let mut x = ProcessDataOut {
            count: 9,
            ..Default::default()
        };
        x.header.cycle = k;
        inputs.exchange = Some(x);
        inputs.timer = k.is_multiple_of(2);
        stage.step(now, &inputs, &mut out);
        answers += usize::from(out.answer.is_some());
        frames += out.frames.frames().len();
        relays += usize::from(out.relay.is_some());
    };
    for k in 1..100 {
        run(k, &mut stage);
    }
    let probe = CyclicAlloc::thread_allocations();
    std::hint::black_box(vec![1u8; 16]);
    assert!(CyclicAlloc::thread_allocations() > probe);
    let before = CyclicAlloc::thread_allocations();
    for k in 100..5100 {
        run(k, &mut stage);
    }
    assert_eq!(CyclicAlloc::thread_allocations() - before, 0);
    assert_eq!(answers, 5099);
    assert!(frames > 2000, "CAN frames ({frames})");
    assert!(relays >= 50, "relay states published ({relays})");
    assert!(stage.sim().powered());
}
