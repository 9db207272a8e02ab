//! The watch's wiring without iceoryx2: real child processes (`/bin/sh`), a recording bus.

use super::*;
use std::path::Path;
use touchplan_ipc::Heartbeat;

#[derive(Default)]
struct Recorder {
    removed: usize,
    rosters: Vec<Roster>,
}

impl Bus for Recorder {
    fn remove_dead_nodes(&mut self) -> usize {
        self.removed += 1;
        0
    }
    fn publish_roster(&mut self, roster: &Roster) {
        self.rosters.push(*roster);
    }
}

fn common() -> CommonArgs {
    use clap::Parser;
    #[derive(Parser)]
    struct A {
        #[command(flatten)]
        c: CommonArgs,
    }
    A::parse_from(["test"]).c
}

fn launch(stage: &str) -> Launch {
    let text = format!(
        "root = \"/\"\n[power]\ntimeout_ms = 100\nrefresh_ms = 10\nrelay = \"sim\"\n\
         [logs]\nmode = \"prefix\"\n[[stage]]\nname = \"one\"\ncommand = \"/bin/sh\"\n{stage}"
    );
    Launch::parse(&text, Path::new("test.toml")).expect("launch")
}

fn beat(pid: u32, state: StageState) -> Heartbeat {
    let mut b = Heartbeat {
        pid,
        state: state as u32,
        ..Default::default()
    };
    touchplan_ipc::write_name(&mut b.stage, "one");
    b
}

fn wait_exit(w: &mut Watch, bus: &mut Recorder, pid: u32) {
    let t0 = Instant::now();
    while w.slots()[0].pid() == pid && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(5));
        w.reap(bus);
    }
}

#[test]
fn a_killed_instance_is_restarted_after_its_iceoryx2_resources_are_removed() {
    let l = launch("args = [\"-c\", \"sleep 30\"]\nbackoff_ms = 0\nmax_restarts = 5\n");
    let mut w = Watch::new(&l, &common());
    let mut bus = Recorder::default();
    w.start(0, &mut bus);
    let first = w.slots()[0].pid();
    assert!(first > 0, "started");
    assert_eq!(bus.removed, 0, "nothing to remove before the first start");
    // The instance reports Ready (from its own process), then dies.
    w.on_beat(&beat(first, StageState::Ready), Origin { pid: first });
    assert!(w.slots()[0].is_ready());
    // SAFETY: killing our own child.
    unsafe { libc::kill(first as i32, libc::SIGKILL) };
    wait_exit(&mut w, &mut bus, first);
    w.check(false, &mut bus);
    let second = w.slots()[0].pid();
    assert!(
        second > 0 && second != first,
        "a new instance: {first} -> {second}"
    );
    assert!(bus.removed >= 1, "the dead instance's resources first");
    assert_eq!(w.slots()[0].life().restarts(), 1);
    assert!(
        bus.rosters
            .iter()
            .any(|r| r.get("one").is_some_and(|e| e.pid == second)),
        "the roster names the new instance"
    );
    w.stop_all();
}

#[test]
fn a_beat_from_another_process_is_counted_as_forged_and_not_taken() {
    let l = launch("args = [\"-c\", \"sleep 30\"]\n");
    let mut w = Watch::new(&l, &common());
    let mut bus = Recorder::default();
    w.start(0, &mut bus);
    let pid = w.slots()[0].pid();
    // The instance's pid in the payload, but sent by another process: ignored.
    w.on_beat(&beat(pid, StageState::Ready), Origin { pid: pid + 1 });
    w.on_beat(&beat(pid, StageState::Fault), Origin { pid: 0 });
    assert!(!w.slots()[0].is_ready(), "a forged Ready was taken");
    assert_eq!(w.slots()[0].state(), None);
    assert_eq!(w.slots()[0].forged(), 2);
    // The real one is taken.
    w.on_beat(&beat(pid, StageState::Ready), Origin { pid });
    assert!(w.slots()[0].is_ready());
    w.stop_all();
}

#[test]
fn a_configuration_error_before_ready_is_not_retried() {
    let l = launch("args = [\"-c\", \"exit 78\"]\nbackoff_ms = 0\nmax_restarts = 5\n");
    let mut w = Watch::new(&l, &common());
    let mut bus = Recorder::default();
    w.start(0, &mut bus);
    let pid = w.slots()[0].pid();
    wait_exit(&mut w, &mut bus, pid);
    w.check(false, &mut bus);
    let why = w.gave_up().expect("given up at once");
    assert!(why.contains("one"), "{why}");
    assert_eq!(w.slots()[0].life().restarts(), 0, "not retried");
    assert_eq!(w.slots()[0].pid(), 0);
}
