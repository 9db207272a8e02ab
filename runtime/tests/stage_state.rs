//! A stage's own state: `Stage::set_state` refuses a change that cannot happen, and its
//! heartbeats never report one (the supervisor reads Running before Ready as ready).

use touchplan_ipc::topics;
use touchplan_runtime::testing::Sandbox;
use touchplan_runtime::{Stage, StageState, Transition};

#[test]
fn impossible_state_changes_are_refused_and_never_reported() {
    let sb = Sandbox::new("stagestate");
    let mut stage = Stage::builder("stagestate")
        .namespace(sb.namespace.clone())
        .iox_settings(sb.settings.clone())
        .create()
        .expect("stage");
    let beats = topics::HEARTBEAT
        .subscriber(stage.node(), &sb.namespace, 64)
        .expect("heartbeats");

    // Running before Ready: refused, nothing changes.
    assert_eq!(stage.set_state(StageState::Running), Transition::Refused);
    assert_eq!(stage.state(), StageState::Starting);
    stage.ready().expect("ready");
    assert_eq!(stage.set_state(StageState::Ready), Transition::Unchanged);
    assert_eq!(stage.set_state(StageState::Running), Transition::Changed);
    assert_eq!(stage.set_state(StageState::Fault), Transition::Changed);
    // A drive that recovers runs again; nothing goes back to Starting.
    assert_eq!(stage.set_state(StageState::Running), Transition::Changed);
    assert_eq!(stage.set_state(StageState::Starting), Transition::Refused);
    stage.shutdown();
    assert_eq!(stage.set_state(StageState::Running), Transition::Refused);
    assert_eq!(stage.state(), StageState::Stopping);
    assert_eq!(stage.refused_transitions(), 3);

    // What the heartbeats said, in order: every change allowed, none of the refused ones.
    let mut seen = Vec::new();
    while let Some(b) = beats.next().expect("receive") {
        let s = StageState::from_code(b.state).expect("a known state");
        if seen.last() != Some(&s) {
            seen.push(s);
        }
    }
    // A periodic beat of the start may have come after the subscription (a slow host).
    if seen.first() == Some(&StageState::Starting) {
        seen.remove(0);
    }
    assert_eq!(
        seen,
        [
            StageState::Ready,
            StageState::Running,
            StageState::Fault,
            StageState::Running,
            StageState::Stopping
        ],
        "the reported states"
    );
    for w in seen.windows(2) {
        assert!(w[0].can_become(w[1]), "{} -> {} reported", w[0], w[1]);
    }
}
