//! The stage clock's lockstep mode (touchplan_ipc::time): its own test binary, since the mode is
//! process-wide.

use touchplan_ipc::time::{self, ClockMode, LOCKSTEP_EPOCH_NS};

#[test]
fn lockstep_time_is_the_inputs_and_never_goes_back() {
    assert_eq!(time::mode(), ClockMode::RealTime);
    let a = time::now_ns();
    assert!(time::now_ns() >= a && a > 0);
    time::set_mode(ClockMode::Lockstep);
    assert_eq!(time::now_ns(), LOCKSTEP_EPOCH_NS);
    let t = LOCKSTEP_EPOCH_NS + 2_000_000;
    assert_eq!(time::advance_to(t), t);
    assert_eq!(
        time::advance_to(LOCKSTEP_EPOCH_NS + 1_000_000),
        t,
        "never back"
    );
    assert_eq!(time::now_ns(), t);
    time::set_mode(ClockMode::RealTime);
    assert!(time::now_ns() >= a);
}
