//! Unit tests of the stage lifecycle: every transition, without processes.
use super::*;
use crate::launch::Launch;
use std::path::Path;

fn spec(extra: &str) -> StageSpec {
    let text = format!("[[stage]]\nname = \"planner\"\ncommand = \"x\"\n{extra}\n");
    Launch::parse(&text, Path::new("t.toml"))
        .expect("launch")
        .stages[0]
        .clone()
}

fn beat(state: StageState, cycles: u64) -> Heartbeat {
    Heartbeat {
        state: state as u32,
        cycles,
        pid: 10,
        ..Default::default()
    }
}

fn up(l: &mut Lifecycle, now: Instant) {
    assert_eq!(l.start(), vec![Action::Spawn]);
    l.started(10, now);
    assert_eq!(l.phase(), Phase::Starting);
    l.beat_from_instance(&beat(StageState::Ready, 0), now);
    assert_eq!(l.phase(), Phase::Up);
    l.beat_from_instance(&beat(StageState::Running, 1), now);
}

fn with_ready_standby(l: &mut Lifecycle, t: Instant) -> Instant {
    let t = t + STANDBY_DELAY;
    l.beat_from_instance(&beat(StageState::Running, 9), t);
    assert_eq!(l.tick(t, true), vec![Action::SpawnStandby]);
    l.standby_started(11);
    l.standby_beat(Some(StageState::Ready));
    assert_eq!(l.standby(), Standby::Ready(11));
    t
}

#[test]
fn a_ready_standby_is_promoted_at_once_whatever_the_backoff() {
    let t0 = Instant::now();
    let mut l = Lifecycle::new(
        &spec("standby = true\nbackoff_ms = 1000\nmax_restarts = 10"),
        t0,
    );
    up(&mut l, t0);
    let mut t = with_ready_standby(&mut l, t0);
    // Three failures in a row, each with a ready standby: promoted at once every time.
    for i in 0..3 {
        t += Duration::from_millis(10);
        let a = l.exited(Exit::Signal(9), "exited: signal 9", t);
        assert_eq!(a, vec![Action::Promote(11)], "failure {i}");
        assert_eq!(
            (l.pid(), l.phase(), l.restarts()),
            (11, Phase::Starting, i + 1)
        );
        l.beat_from_instance(&beat(StageState::Running, 5), t);
        t = with_ready_standby(&mut l, t);
    }
}

/// A due time the tick does not act on would make the watch loop spin.
fn assert_due_means_work(l: &mut Lifecycle, now: Instant, running: bool, what: &str) {
    if let Some(due) = l.next_due(running)
        && due <= now
    {
        let a = l.tick(now, running);
        assert!(
            !a.is_empty(),
            "{what}: due {due:?} <= now, but tick does nothing"
        );
    }
}

#[test]
fn a_due_time_in_the_past_always_has_work_behind_it() {
    let t0 = Instant::now();
    let mut l = Lifecycle::new(
        &spec(
            "standby = true
max_restarts = 10",
        ),
        t0,
    );
    up(&mut l, t0);
    let t = with_ready_standby(&mut l, t0);
    assert_eq!(l.exited(Exit::Signal(9), "k", t), vec![Action::Promote(11)]);
    // The promoted instance has not reported Ready yet; its standby is due later.
    let late = t + STANDBY_DELAY * 3;
    assert_due_means_work(&mut l, late, true, "promoted, not yet Ready");
    assert_due_means_work(&mut l, late, false, "pipeline not running");
    l.beat_from_instance(&beat(StageState::Ready, 0), late);
    assert_due_means_work(&mut l, late, false, "Up, pipeline not running");
    assert_eq!(l.next_due(true).map(|d| d <= late), Some(true));
    assert_eq!(l.tick(late, true), vec![Action::SpawnStandby]);
}

#[test]
fn without_a_ready_standby_cold_starts_back_off() {
    let t0 = Instant::now();
    let mut l = Lifecycle::new(&spec("backoff_ms = 10\nmax_restarts = 5"), t0);
    up(&mut l, t0);
    // The first restart in a window is immediate.
    assert_eq!(l.exited(Exit::Code(1), "exited 1", t0), vec![Action::Spawn]);
    l.started(20, t0);
    let a = l.exited(Exit::Code(1), "exited 1", t0);
    assert!(a.is_empty(), "{a:?}");
    assert_eq!(
        l.phase(),
        Phase::BackingOff {
            at: t0 + Duration::from_millis(10)
        }
    );
    assert!(l.tick(t0 + Duration::from_millis(5), true).is_empty());
    assert_eq!(
        l.tick(t0 + Duration::from_millis(10), true),
        vec![Action::Spawn]
    );
}

#[test]
fn a_promoted_instance_that_fails_too_falls_back_to_a_cold_start() {
    let t0 = Instant::now();
    let mut l = Lifecycle::new(&spec("standby = true\nmax_restarts = 10"), t0);
    up(&mut l, t0);
    let t = with_ready_standby(&mut l, t0);
    assert_eq!(l.exited(Exit::Signal(9), "k", t), vec![Action::Promote(11)]);
    // The promoted one dies before the next standby: a cold start (backoff 10 ms).
    let a = l.exited(Exit::Signal(9), "k", t);
    assert!(a.is_empty(), "{a:?}");
    assert!(matches!(l.phase(), Phase::BackingOff { .. }));
    assert_eq!(
        l.tick(t + Duration::from_millis(10), true),
        vec![Action::Spawn]
    );
}

#[test]
fn a_configuration_error_before_ready_is_not_retried() {
    let t0 = Instant::now();
    let mut l = Lifecycle::new(&spec("standby = true"), t0);
    assert_eq!(l.start(), vec![Action::Spawn]);
    l.started(10, t0);
    let a = l.exited(Exit::Code(78), "exited: exit status: 78", t0);
    assert!(
        matches!(a.as_slice(), [Action::GiveUp(m)] if m.contains("configuration error")),
        "{a:?}"
    );
    assert_eq!(l.phase(), Phase::GivenUp);
    // After it was once Ready, exit 78 is an ordinary failure (restarted).
    let mut l = Lifecycle::new(&spec(""), t0);
    up(&mut l, t0);
    assert_eq!(l.exited(Exit::Code(78), "78", t0), vec![Action::Spawn]);
}

#[test]
fn silent_stalled_and_faulted_instances_are_ended() {
    let t0 = Instant::now();
    let mut l = Lifecycle::new(
        &spec("heartbeat_timeout_ms = 200\nstall_timeout_ms = 1000\nmax_restarts = 10"),
        t0,
    );
    up(&mut l, t0);
    assert!(l.tick(t0 + Duration::from_millis(150), true).is_empty());
    let a = l.tick(t0 + Duration::from_millis(201), true);
    assert_eq!(a.first(), Some(&Action::Kill));
    assert!(l.note().contains("silent"), "{}", l.note());
    // Stalled: beats keep coming, cycles do not move.
    l.started(12, t0);
    let mut t = t0;
    l.beat_from_instance(&beat(StageState::Running, 7), t);
    for _ in 0..10 {
        t += Duration::from_millis(100);
        l.beat_from_instance(&beat(StageState::Running, 7), t);
        assert!(l.tick(t, true).is_empty());
    }
    t += Duration::from_millis(100);
    l.beat_from_instance(&beat(StageState::Running, 7), t);
    assert_eq!(l.tick(t, true).first(), Some(&Action::Kill));
    assert!(l.note().contains("stalled"), "{}", l.note());
    // A Fault seen between two looks is not hidden by a later Running beat.
    l.started(13, t);
    l.beat_from_instance(&beat(StageState::Fault, 1), t);
    l.beat_from_instance(&beat(StageState::Running, 2), t);
    assert_eq!(l.tick(t, true).first(), Some(&Action::Kill));
}

#[test]
fn a_critical_stage_cuts_power_on_failure_and_on_fault() {
    let t0 = Instant::now();
    let mut l = Lifecycle::new(&spec("critical = true"), t0);
    up(&mut l, t0);
    l.beat_from_instance(&beat(StageState::Fault, 2), t0);
    let a = l.tick(t0, true);
    assert!(
        matches!(a.as_slice(), [Action::CutPower(m)] if m.contains("reports Fault")),
        "{a:?}"
    );
    assert!(l.is_alive(), "a faulted critical stage keeps running");
    let a = l.exited(Exit::Signal(9), "exited: signal 9", t0);
    assert!(matches!(a.first(), Some(Action::CutPower(m)) if m.contains("critical")));
}

#[test]
fn past_the_intensity_the_stage_is_given_up() {
    let t0 = Instant::now();
    let mut l = Lifecycle::new(&spec("max_restarts = 1\nstandby = true"), t0);
    up(&mut l, t0);
    assert_eq!(l.exited(Exit::Code(1), "x", t0), vec![Action::Spawn]);
    l.started(20, t0);
    l.beat_from_instance(&beat(StageState::Running, 1), t0);
    let t = with_ready_standby(&mut l, t0);
    let a = l.exited(Exit::Code(1), "x", t);
    assert_eq!(a[0], Action::KillStandby(11));
    assert!(matches!(&a[1], Action::GiveUp(m) if m.contains("giving up")));
    assert_eq!(l.phase(), Phase::GivenUp);
}

#[test]
fn a_requested_restart_terminates_then_starts_again_uncounted() {
    let t0 = Instant::now();
    let mut l = Lifecycle::new(&spec("max_restarts = 0"), t0);
    up(&mut l, t0);
    let stop = Duration::from_secs(2);
    assert_eq!(
        l.request_restart(t0, stop, true),
        Ok(vec![Action::Terminate])
    );
    assert!(l.request_restart(t0, stop, true).is_err(), "twice");
    // It exits on SIGTERM: started again at once, although max_restarts = 0.
    assert_eq!(l.exited(Exit::Code(0), "exited 0", t0), vec![Action::Spawn]);
    l.started(30, t0);
    // One that ignores SIGTERM is killed at the stop timeout, then started again.
    l.beat_from_instance(&beat(StageState::Running, 1), t0);
    l.request_restart(t0, stop, true).expect("restart");
    assert!(l.tick(t0 + Duration::from_secs(1), true).is_empty());
    assert_eq!(l.tick(t0 + stop, true), vec![Action::Kill, Action::Spawn]);
    let mut c = Lifecycle::new(&spec("critical = true"), t0);
    up(&mut c, t0);
    assert!(c.request_restart(t0, stop, true).is_err());
}
