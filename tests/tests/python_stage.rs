//! A stage written in another language: the Python planner of examples/python (iceoryx2 0.10.0
//! from PyPI) swapped in by examples/python/launch.toml runs the pipeline, and the robot does
//! what it says.
//!
//! Needs a python3 with `import iceoryx2` at version 0.10.0: env `TOUCHPLAN_PYTHON` (the path of
//! a python3, e.g. a venv's `bin/python3`), else `python3` on PATH. Without one the end-to-end
//! test prints a notice and passes without running (CI may not have it); the layout check needs
//! only a python3.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;
use touchplan_ipc::*;
use touchplan_tests::{Pipeline, STAGES, Sandbox, repo_root, until};
const IOX2_VERSION: &str = "0.10.0";

fn python() -> String {
    std::env::var("TOUCHPLAN_PYTHON")
        .ok()
        .filter(|p| !p.is_empty())
        .unwrap_or_else(|| "python3".into())
}

/// Runs `python -c code`; its stdout if it succeeded.
fn python_eval(code: &str) -> Result<String, String> {
    let py = python();
    match Command::new(&py).args(["-c", code]).output() {
        Ok(o) if o.status.success() => Ok(String::from_utf8_lossy(&o.stdout).trim().to_string()),
        Ok(o) => Err(format!(
            "{py}: {}",
            String::from_utf8_lossy(&o.stderr).trim()
        )),
        Err(e) => Err(format!("cannot run {py}: {e}")),
    }
}

/// The interpreter's own path (a venv's python keeps its venv) if it has iceoryx2 0.10.0.
fn python_with_iceoryx2() -> Result<PathBuf, String> {
    let out = python_eval(
        "import sys, importlib.metadata as m, iceoryx2; print(m.version('iceoryx2')); print(sys.executable)",
    )?;
    let mut lines = out.lines();
    let version = lines.next().unwrap_or_default();
    let exe = lines.next().unwrap_or_default();
    if version != IOX2_VERSION {
        return Err(format!(
            "{}: iceoryx2 {version}, need {IOX2_VERSION}",
            python()
        ));
    }
    if exe.is_empty() {
        return Err(format!("{}: no sys.executable", python()));
    }
    Ok(PathBuf::from(exe))
}

/// A directory holding a `python3` that runs `exe` (put first on PATH: the launch file's
/// `command = "python3"` then runs the chosen interpreter, with the same pid).
fn python3_shim(sb: &Sandbox, exe: &Path) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let dir = sb.dir.join("bin");
    std::fs::create_dir_all(&dir).expect("shim dir");
    let exe = exe.to_string_lossy();
    assert!(!exe.contains('\''), "python path with a quote: {exe}");
    let shim = dir.join("python3");
    std::fs::write(&shim, format!("#!/bin/sh\nexec '{exe}' \"$@\"\n")).expect("write shim");
    std::fs::set_permissions(&shim, std::fs::Permissions::from_mode(0o755)).expect("chmod shim");
    dir
}

#[test]
fn the_python_types_match_layout_md() {
    let script = repo_root().join("examples/python/check_layout.py");
    let out = match Command::new(python()).arg(&script).output() {
        Ok(o) => o,
        Err(e) => {
            eprintln!(
                "NOTICE: skipping the Python layout check: cannot run {}: {e}",
                python()
            );
            return;
        }
    };
    assert!(
        out.status.success(),
        "examples/python/touchplan_types.py does not match ipc/LAYOUT.md:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_planner_written_in_python_runs_the_pipeline() {
    let exe = match python_with_iceoryx2() {
        Ok(exe) => exe,
        Err(why) => {
            eprintln!(
                "NOTICE: skipping the Python stage test ({why}); \
                 `pip install iceoryx2=={IOX2_VERSION}` and set TOUCHPLAN_PYTHON to run it"
            );
            return;
        }
    };
    let sb = Sandbox::new("python");
    let shim = python3_shim(&sb, &exe);
    let path = std::env::var("PATH").unwrap_or_default();
    let p = Pipeline::launch_with(sb, "examples/python/launch.toml", &STAGES, |up| {
        up.env("PATH", format!("{}:{path}", shim.display()));
    });

    // The planner stage is a Python interpreter running examples/python/planner.py.
    let planner_pid = p.pid("planner");
    let exe = std::fs::read_link(format!("/proc/{planner_pid}/exe")).expect("planner exe");
    let cmdline = std::fs::read(format!("/proc/{planner_pid}/cmdline")).expect("cmdline");
    let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
    assert!(
        exe.file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with("python")),
        "the planner stage runs {}",
        exe.display()
    );
    assert!(
        cmdline.contains("examples/python/planner.py"),
        "the planner stage runs {cmdline}"
    );

    let joints = topics::JOINT_STATE
        .subscriber(&p.node, &p.sb.namespace, 16)
        .expect("js");
    let commands = topics::JOINT_COMMAND
        .subscriber(&p.node, &p.sb.namespace, 16)
        .expect("commands");
    let powered = |js: &JointState| {
        js.flags & JointState::POWERED != 0 && js.flags & JointState::ENABLED != 0
    };
    let q0 = until(Duration::from_secs(20), || {
        joints.latest().expect("rx").filter(powered)
    })
    .expect("power never came on");

    // Its commands follow the contract: velocity mode, the joint state's cycle, seq +1.
    let mut seen: Vec<JointCommand> = Vec::new();
    until(Duration::from_secs(5), || {
        commands.for_each(|c| seen.push(*c)).expect("rx");
        (seen.len() >= 8).then_some(())
    })
    .expect("no joint commands from the Python planner");
    for c in &seen {
        assert_eq!(c.mode, JointCommand::VELOCITY, "{c:?}");
        assert_eq!(c.count, q0.count, "{c:?}");
        assert!(c.header.cycle > 0 && c.header.t_cycle_ns > 0, "{c:?}");
        assert!(c.header.t_produced_ns >= c.header.t_cycle_ns, "{c:?}");
        assert!(c.velocity.iter().all(|v| v.abs() <= 0.2 + 1e-12), "{c:?}");
    }
    for w in seen.windows(2) {
        assert!(w[1].header.seq > w[0].header.seq, "seq not increasing");
        assert!(
            w[1].header.cycle > w[0].header.cycle,
            "cycle not increasing"
        );
    }

    // The planner moves joint 2 by +0.2 rad from where it started (gain 2/s, 0.2 rad/s).
    let moved = until(Duration::from_secs(15), || {
        joints
            .latest()
            .expect("rx")
            .filter(|js| js.position[2] - q0.position[2] > 0.1)
    });
    let last = joints.latest().expect("rx").unwrap_or(q0);
    assert!(
        moved.is_some(),
        "joint 2 did not follow the Python planner: {} -> {}",
        q0.position[2],
        last.position[2]
    );
    for i in (0..q0.count as usize).filter(|&i| i != 2) {
        assert!(
            (last.position[i] - q0.position[i]).abs() < 0.02,
            "joint {i} moved: {} -> {}",
            q0.position[i],
            last.position[i]
        );
    }

    drop((joints, commands));
    // Clean stop, nothing left, and the invariants held with a planner in Python.
    let inv = p.stop();
    eprintln!("{}", inv.summary());
}
