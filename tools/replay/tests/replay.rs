//! `touchplan replay` on a short lockstep recording of the elastic-band scene (the feedback
//! controller, 0.6 s after the goal): the shipped planner's library step reproduces the
//! recorded outputs exactly, and so does the shipped planner binary fed across processes; the
//! example joint planner swapped in gives a named nonzero difference; a recording without the
//! planner's inputs is a clear error.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use touchplan_experiment::lockstep::Scene;
use touchplan_experiment::recording::{SceneFiles, run_recorded};
use touchplan_replay::{Options, ReplayError, StageKind, replay};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("root")
}

/// The test binary's directory, below cargo's per-target scratch directory (emptied at every
/// run, so nothing accumulates; the tests remove the replays they write).
fn dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("replay-tests");
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("test dir");
        d
    })
}

/// A lockstep recording of the feedback controller, made once per test binary.
fn recording() -> &'static Path {
    static REC: OnceLock<PathBuf> = OnceLock::new();
    REC.get_or_init(|| {
        let root = root();
        let sim = Path::new("config/experiments/elastic_band/sim.toml");
        let planner = Path::new("config/experiments/elastic_band/feedback.toml");
        let goal = Path::new("config/experiments/elastic_band/goal.toml");
        let scene = Scene::load(&root, sim, planner, goal, 0.6).expect("scene");
        let files = SceneFiles {
            root: root.clone(),
            controller: "feedback".into(),
            planner_config: root.join(planner),
            sim_config: root.join(sim),
            goal: root.join(goal),
        };
        let out = dir().join("feedback.mcap");
        let t0 = std::time::Instant::now();
        let trace = run_recorded(&scene, &files, &out).expect("lockstep recording");
        eprintln!(
            "lockstep recording: {} cycles after the goal in {:.2} s",
            trace.samples.len(),
            t0.elapsed().as_secs_f64()
        );
        out
    })
}

/// The sandbox of a replay across processes is gone (iceoryx2 root and shared memory).
fn sandbox_removed(out: &touchplan_replay::Outcome) {
    let sb = out.sandbox.as_ref().expect("a sandbox");
    assert!(!sb.root.exists(), "{} left behind", sb.root.display());
    assert!(
        sb.shm_files().is_empty(),
        "left behind: {:?}",
        sb.shm_files()
    );
}

/// Options replaying the recording into the workspace binary `exe` (the replay's recording
/// `out` in the test directory, removed when the second value drops).
fn across(out: &str, exe: &str) -> (Options, Cleanup) {
    let mut o = Options::new(recording(), StageKind::Planner);
    let out_path = dir().join(out);
    o.out = Some(out_path.clone());
    o.command = Some(touchplan_tests::bin(exe));
    (o, Cleanup(vec![out_path]))
}

struct Cleanup(Vec<PathBuf>);
impl Drop for Cleanup {
    fn drop(&mut self) {
        for p in &self.0 {
            let _ = std::fs::remove_file(p);
        }
    }
}

#[test]
fn the_shipped_planner_replayed_on_its_own_lockstep_recording_gives_zero_difference() {
    let rec = recording();
    let mut o = Options::new(rec, StageKind::Planner);
    o.out = Some(dir().join("library.mcap"));
    let _c = Cleanup(vec![dir().join("library.mcap")]);
    let out = replay(&o).expect("replay");
    eprintln!(
        "library replay: {} cycles in {:.2} s\n{}",
        out.cycles,
        out.wall.as_secs_f64(),
        out.comparison
    );
    assert!(out.cycles > 1000, "startup and run: {} cycles", out.cycles);
    for t in &out.comparison.topics {
        assert!(t.compared > 1000 && t.compared == t.recorded, "{t}");
        assert!(t.fields.len() > 10, "every field compared: {t}");
        for f in &t.fields {
            assert_eq!(f.differing, 0, "{} {}: {t}", t.topic, f.field);
        }
    }
    assert!(out.comparison.identical(), "{}", out.comparison);
    assert!(
        out.comparison
            .to_string()
            .contains("every output identical")
    );
    // the configuration came from the recording's metadata, not from flags
    assert!(
        out.replaced_by.contains("feedback.toml"),
        "{}",
        out.replaced_by
    );
    // the replay's recording holds the outputs, and replaying it again gives the same
    let mut again = Options::new(dir().join("library.mcap"), StageKind::Planner);
    again.out = Some(dir().join("library-again.mcap"));
    let _c2 = Cleanup(vec![dir().join("library-again.mcap")]);
    let out2 = replay(&again).expect("replay of the replay");
    assert!(out2.comparison.identical(), "{}", out2.comparison);
}

#[test]
fn the_shipped_planner_binary_fed_across_processes_gives_zero_difference() {
    let (mut o, _c) = across("binary.mcap", "touchplan-planner");
    o.args = vec![
        "--config".into(),
        root()
            .join("config/experiments/elastic_band/feedback.toml")
            .display()
            .to_string(),
    ];
    let out = replay(&o).expect("replay");
    eprintln!(
        "process replay (touchplan-planner): {} cycles in {:.2} s\n{}",
        out.cycles,
        out.wall.as_secs_f64(),
        out.comparison
    );
    assert!(out.notes.is_empty(), "{:?}", out.notes);
    assert!(out.comparison.identical(), "{}", out.comparison);
    sandbox_removed(&out);
}

#[test]
fn the_example_joint_planner_swapped_in_gives_a_named_nonzero_difference() {
    let (mut o, _c) = across("example.mcap", "touchplan-example-joint-planner");
    o.args = vec![
        "--joint".into(),
        "2".into(),
        "--offset".into(),
        "0.2".into(),
    ];
    // it takes no goals: a short acknowledgement wait
    o.waits.goal_ack = std::time::Duration::from_millis(200);
    let out = replay(&o).expect("replay");
    let text = out.comparison.to_string();
    eprintln!(
        "process replay (example joint planner): {} cycles in {:.2} s\n{text}",
        out.cycles,
        out.wall.as_secs_f64()
    );
    assert!(!out.comparison.identical());
    sandbox_removed(&out);
    let cmd = out
        .comparison
        .topic("planner/joint_command")
        .expect("commands");
    assert_eq!(
        cmd.compared, cmd.recorded,
        "a command for every cycle: {cmd}"
    );
    // joint 2 is driven towards +0.2 rad (velocity up to 0.2 rad/s), every other joint held
    // where it was at the start: joint 2's velocity differs most, from the first cycle on
    let v2 = cmd.field("velocity[2]").expect("velocity[2]");
    assert!(v2.max_abs > 0.1 && v2.first_cycle.is_some(), "{cmd}");
    for f in cmd
        .fields
        .iter()
        .filter(|f| f.field.starts_with("velocity["))
    {
        assert!(f.max_abs <= v2.max_abs, "{}: {cmd}", f.field);
    }
    // the step's bookkeeping is the same: one command per cycle, its cycle and time copied
    for f in ["count", "mode", "header.cycle", "header.t_cycle_ns"] {
        assert_eq!(cmd.field(f).expect(f).differing, 0, "{f}: {cmd}");
    }
    assert!(text.contains("velocity[2]"), "{text}");
    // it publishes no status: every recorded one is missing
    let st = out.comparison.topic("planner/status").expect("status");
    assert_eq!((st.replayed, st.missing.0), (0, st.recorded), "{st}");
    assert!(
        text.contains("replay: outputs differ: planner/joint_command "),
        "{text}"
    );
    assert_eq!(
        out.notes.len(),
        1,
        "the goal was not acknowledged: {:?}",
        out.notes
    );
}

#[test]
fn a_recording_without_the_planners_inputs_is_a_clear_error() {
    use touchplan_ipc::registry::{self, RawSample};
    use touchplan_record::context::ContextBuilder;
    use touchplan_record::file::SampleFile;
    let ns = touchplan_ipc::Namespace::new("t").expect("ns");
    let ctx = ContextBuilder {
        no_urdf: true,
        ..Default::default()
    }
    .build("t")
    .expect("context");
    let js_t = registry::info(&touchplan_ipc::topics::JOINT_STATE).expect("js");
    let cf_t = registry::info(&touchplan_ipc::topics::CONTACT_FORCE).expect("cf");
    // joint states only
    let path = dir().join("no-contact.mcap");
    let _c = Cleanup(vec![path.clone(), dir().join("no-js.mcap")]);
    let mut f = SampleFile::create(&path, &ns, &[js_t, cf_t], &ctx, false, 10, 0).expect("file");
    for k in 1..=5u64 {
        let mut js = touchplan_ipc::JointState::default();
        js.header.cycle = k;
        f.write(&RawSample::new(js_t, &js).expect("js"), k, k)
            .expect("write");
    }
    f.finish().expect("finish");
    let e = replay(&Options::new(&path, StageKind::Planner)).expect_err("no contact forces");
    let msg = e.to_string();
    assert!(
        matches!(
            e,
            ReplayError::MissingInput {
                topic: "filter/contact_force",
                ..
            }
        ),
        "{msg}"
    );
    assert!(
        msg.contains("no filter/contact_force messages") && msg.contains("planner"),
        "{msg}"
    );
    assert!(msg.contains("no-contact.mcap"), "names the file: {msg}");
    // nothing at all
    let path = dir().join("no-js.mcap");
    SampleFile::create(&path, &ns, &[js_t], &ctx, false, 10, 0)
        .expect("file")
        .finish()
        .expect("finish");
    let e = replay(&Options::new(&path, StageKind::Planner)).expect_err("no joint states");
    assert!(
        e.to_string().contains("no ethercat/joint_state messages"),
        "{e}"
    );
    // not an MCAP file
    let e =
        replay(&Options::new(root().join("README.md"), StageKind::Planner)).expect_err("not MCAP");
    assert!(e.to_string().contains("README.md"), "{e}");
}

#[test]
fn a_stage_that_gives_no_output_is_a_named_fault_and_its_sandbox_is_removed() {
    // The sim stage reports Ready in the sandbox and never publishes a joint command.
    let (mut o, _c) = across("silent.mcap", "touchplan-sim");
    o.workdir = Some(root());
    o.waits.output = std::time::Duration::from_millis(300);
    let before: Vec<_> = leftovers();
    let e = replay(&o).expect_err("no output");
    assert!(
        matches!(
            e,
            ReplayError::NoOutput {
                cycle: 1,
                topic: "planner/joint_command",
                ..
            }
        ),
        "{e}"
    );
    assert!(
        e.to_string().contains(
            "the stage gave no output for cycle 1 (no planner/joint_command within 0.3 s)"
        ),
        "{e}"
    );
    // its sandbox went with the error (the other tests' come and go meanwhile: wait for them)
    let t0 = std::time::Instant::now();
    let new = || -> Vec<PathBuf> {
        leftovers()
            .into_iter()
            .filter(|p| !before.contains(p))
            .collect()
    };
    while !new().is_empty() && t0.elapsed() < std::time::Duration::from_secs(30) {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert!(new().is_empty(), "left behind: {:?}", new());
}

/// This test binary's replay sandboxes that exist now.
fn leftovers() -> Vec<PathBuf> {
    let tag = format!("touchplan-replay-{}x", std::process::id());
    std::fs::read_dir(std::env::temp_dir())
        .map(|d| {
            d.flatten()
                .map(|e| e.path())
                .filter(|p| {
                    p.file_name()
                        .is_some_and(|n| n.to_string_lossy().starts_with(&tag))
                })
                .collect()
        })
        .unwrap_or_default()
}
