//! What a user sees and types ("eyes and hands"): logs through a pipe carry no escape codes,
//! `--log-format json` is JSON line by line with the stage's name in every line (also for what a
//! stage prints that is not JSON, and in its log file), `touchplan status | stop | restart`
//! without a supervisor answer at once with what to check, a closed pipe ends a command quietly,
//! `restart` names the new instance, an empty recording and its report are errors, and a stage
//! started from another directory finds its default configuration.

use std::collections::{BTreeMap, BTreeSet};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};
use touchplan_ipc::{StageState, topics};
use touchplan_tests::{Sandbox, repo_root, until};

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// `config/launch/sim.toml` with the planner's output in `<dir>/log/planner.log`.
fn launch_with_planner_file(sb: &Sandbox) -> std::path::PathBuf {
    let log_dir = sb.dir.join("log");
    let text = touchplan_tests::shipped_launch("config/launch/sim.toml")
        .replace(
            "dir = \"log\"",
            &format!("dir = {:?}", log_dir.display().to_string()),
        )
        .replace(
            "args = [\"--config\", \"config/planner/default.toml\"]",
            "args = [\"--config\", \"config/planner/default.toml\"]\nlog = \"file\"",
        );
    assert!(
        text.contains("log = \"file\""),
        "the planner stage was not found"
    );
    let launch = sb.dir.join("launch.toml");
    std::fs::write(&launch, text).expect("write launch");
    launch
}

/// `touchplan up LAUNCH --duration S` with both streams captured (`2>&1 | cat`), info logs.
fn up(sb: &Sandbox, launch: &std::path::Path, seconds: u32, json: bool) -> Output {
    let mut c = sb.command("touchplan");
    if json {
        c.args(["--log-format", "json"]);
    }
    c.arg("up")
        .arg(launch)
        .args(["--duration", &seconds.to_string()])
        .env("TOUCHPLAN_LOG", "info")
        .env_remove("NO_COLOR")
        .env_remove(touchplan_runtime::cli::COLOR_ENV)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c.output().expect("run touchplan up")
}

#[test]
fn logs_through_a_pipe_have_no_escape_codes() {
    let sb = Sandbox::new("nocolor");
    let launch = launch_with_planner_file(&sb);
    let out = up(&sb, &launch, 8, false);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "touchplan up: {stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    let with_esc = lines.iter().filter(|l| l.contains('\x1b')).count();
    eprintln!(
        "touchplan up 2>&1 | cat: {} lines, {with_esc} with an escape code",
        lines.len()
    );
    assert_eq!(with_esc, 0, "escape codes in a pipe:\n{stderr}");
    assert!(!stdout.contains('\x1b'));
    // Human lines keep the stage prefix; every stage in prefix mode said something.
    for stage in ["sim", "ethercat", "tactile", "filter"] {
        assert!(
            lines
                .iter()
                .any(|l| l.starts_with(&format!("{stage:>9} | "))),
            "no prefixed line of {stage}:\n{stderr}"
        );
    }
    assert!(
        lines.iter().any(|l| l.contains("all stages ready")),
        "{stderr}"
    );
    // A log file is no terminal either.
    let log = std::fs::read_to_string(sb.dir.join("log/planner.log")).expect("planner.log");
    assert!(log.lines().count() >= 2, "{log}");
    assert!(!log.contains('\x1b'), "escape codes in planner.log:\n{log}");
}

/// Parses every line as a JSON object; returns the lines' `stage` values.
fn json_lines(what: &str, text: &str) -> Vec<serde_json::Value> {
    text.lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l)
                .unwrap_or_else(|e| panic!("{what}: not a JSON line ({e}): {l:?}"));
            assert!(
                v["stage"].as_str().is_some_and(|s| !s.is_empty()),
                "{what}: no stage field: {l}"
            );
            v
        })
        .collect()
}

#[test]
fn json_logs_parse_line_by_line_with_the_stage_field() {
    let sb = Sandbox::new("jsonlog");
    let launch = launch_with_planner_file(&sb);
    let out = up(&sb, &launch, 8, true);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "touchplan up: {stderr}");
    assert!(stdout.is_empty(), "{stdout}");
    let lines = json_lines("touchplan up --log-format json", &stderr);
    let stages: BTreeSet<&str> = lines.iter().filter_map(|v| v["stage"].as_str()).collect();
    eprintln!(
        "touchplan --log-format json up: {} JSON lines, stages {stages:?}",
        lines.len()
    );
    for s in ["touchplan", "sim", "ethercat", "tactile", "filter"] {
        assert!(stages.contains(s), "no line of {s}: {stages:?}\n{stderr}");
    }
    assert!(!stderr.contains(" | "), "a prefix in JSON mode:\n{stderr}");
    // The planner's own file: JSON lines too, its start markers included.
    let log = std::fs::read_to_string(sb.dir.join("log/planner.log")).expect("planner.log");
    let file = json_lines("planner.log", &log);
    assert!(file.iter().all(|v| v["stage"] == "planner"), "{log}");
    assert!(
        file.iter().any(|v| v["fields"]["message"]
            .as_str()
            .is_some_and(|m| m.contains("touchplan: starting stage planner"))),
        "{log}"
    );
}

#[test]
fn json_mode_wraps_what_a_stage_prints_that_is_not_json() {
    let sb = Sandbox::new("jsonwrap");
    let launch = sb.dir.join("talker.toml");
    std::fs::write(
        &launch,
        r#"
[[stage]]
name = "talker"
command = "/bin/sh"
args = ["-c", "echo 'plain text on stdout'; echo '{\"msg\":\"json without a stage\"}'; echo \"thread 'main' panicked at src/main.rs:1:1:\" >&2; printf '\\033[31mred\\033[0m\\n' >&2; exit 3"]
max_restarts = 1
backoff_ms = 5
"#,
    )
    .expect("write launch");
    let out = up(&sb, &launch, 30, true);
    let (_, stderr) = text(&out);
    assert!(!out.status.success(), "a stage that always fails: {stderr}");
    let lines = json_lines("touchplan up (talker)", &stderr);
    let talker: Vec<&serde_json::Value> = lines.iter().filter(|v| v["stage"] == "talker").collect();
    let messages: Vec<(&str, &str)> = talker
        .iter()
        .filter_map(|v| Some((v["stream"].as_str()?, v["fields"]["message"].as_str()?)))
        .collect();
    assert!(
        messages.contains(&("stdout", "plain text on stdout")),
        "{stderr}"
    );
    assert!(
        messages.contains(&("stderr", "thread 'main' panicked at src/main.rs:1:1:")),
        "{stderr}"
    );
    assert!(
        messages.contains(&("stderr", "red")),
        "escapes kept: {stderr}"
    );
    assert!(
        talker.iter().any(|v| v["msg"] == "json without a stage"),
        "a JSON line without a stage gets one: {stderr}"
    );
    assert!(!stderr.contains('\x1b'), "{stderr}");
}

/// `touchplan ARGS` in `sb`, timed.
fn touchplan(sb: &Sandbox, args: &[&str]) -> (Output, Duration) {
    let t0 = Instant::now();
    let o = sb.command("touchplan").args(args).output().expect("run");
    (o, t0.elapsed())
}

#[test]
fn client_commands_without_a_supervisor_answer_at_once_with_what_to_check() {
    let sb = Sandbox::new("nosup2");
    for (args, old_wait) in [
        (&["status"][..], 2.0),
        (&["status", "--json"][..], 2.0),
        (&["stop"][..], 5.0),
        (&["restart", "planner"][..], 5.0),
    ] {
        let (o, took) = touchplan(&sb, args);
        let (stdout, err) = text(&o);
        eprintln!(
            "touchplan {args:?}: exit {:?} after {took:?}: {err}",
            o.status.code()
        );
        assert_eq!(o.status.code(), Some(1), "{args:?}: {stdout}{err}");
        // The answer comes from the look-up, not from a timed-out call.
        assert!(
            err.contains(&format!(
                "no supervisor serves namespace \"{}\"",
                sb.namespace
            )) && err.contains("does not exist")
                && err.contains("TOUCHPLAN_IOX2_ROOT")
                && err.contains(&sb.settings.root.display().to_string())
                && !err.contains("no answer"),
            "{args:?}: {err}"
        );
        assert!(took.as_secs_f64() < old_wait, "{args:?} took {took:?}");
        assert!(stdout.is_empty(), "{stdout}");
    }
    // Nothing was created by asking.
    let left = sb.leftovers();
    assert!(
        left.iter()
            .all(|p| !p.to_string_lossy().contains("control")),
        "{left:#?}"
    );
}

#[test]
fn version_and_the_experiments_usage_say_touchplan() {
    let sb = Sandbox::new("names");
    let (o, _) = touchplan(&sb, &["--version"]);
    let (stdout, _) = text(&o);
    assert!(o.status.success());
    assert!(
        stdout.starts_with("touchplan ") && !stdout.contains("supervisor"),
        "{stdout}"
    );
    let (o, _) = touchplan(&sb, &["experiment", "--help"]);
    let (stdout, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        stdout.contains("Usage: touchplan experiment") && !stdout.contains("touchplan-experiment"),
        "{stdout}"
    );
}

/// A supervisor of one non-critical stage (the sim, Ready: without an ethercat stage it never
/// runs), the supervisor itself Running.
fn one_stage(sb: &mut Sandbox) -> touchplan_ipc::IoxNode {
    let launch = sb.dir.join("one.toml");
    std::fs::write(
        &launch,
        format!("root = {:?}\n", repo_root().display().to_string())
            + r#"
[[stage]]
name = "sim"
command = "touchplan-sim"
args = ["--config", "config/sim/default.toml"]
"#,
    )
    .expect("write launch");
    let mut up = sb.command("touchplan");
    up.arg("up").arg(&launch);
    sb.spawn("supervisor", up);
    let node = sb.node("test");
    // The supervisor serves from the start and runs once its stage is Ready (120 s: the first
    // test may build the binaries).
    let running = until(Duration::from_secs(120), || {
        let (o, _) = touchplan(sb, &["status", "--json"]);
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).ok()?;
        (v["state"] == "running").then_some(())
    });
    assert!(running.is_some(), "the supervisor did not reach Running");
    node
}

#[test]
fn a_closed_pipe_ends_status_quietly_and_restart_names_the_new_pid() {
    let mut sb = Sandbox::new("pipe");
    let node = one_stage(&mut sb);

    // The reader is gone before anything is written: EPIPE on the first line.
    for args in [
        &["status"][..],
        &["status", "--json"],
        &["status", "--watch"],
    ] {
        let mut child = sb
            .command("touchplan")
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn");
        drop(child.stdout.take());
        let o = child.wait_with_output().expect("wait");
        let (_, err) = text(&o);
        assert!(
            o.status.success() && !err.contains("panicked") && !err.contains("Broken pipe"),
            "touchplan {args:?} into a closed pipe: {:?} {err}",
            o.status
        );
    }
    // The shell's way.
    let o = Command::new("bash")
        .args([
            "-o",
            "pipefail",
            "-c",
            &format!(
                "{} status --watch --interval 0.01 | head -1",
                touchplan_tests::bin("touchplan").display()
            ),
        ])
        .envs(
            sb.command("touchplan")
                .get_envs()
                .filter_map(|(k, v)| Some((k.to_owned(), v?.to_owned()))),
        )
        .output()
        .expect("bash");
    let (stdout, err) = text(&o);
    assert!(
        o.status.success(),
        "touchplan status --watch | head -1: {err}"
    );
    assert!(stdout.starts_with("supervisor pid"), "{stdout}");
    assert!(!err.contains("panicked"), "{err}");

    // restart: first the old pid, then the new one once it runs.
    let old = status_pid(&sb, "sim");
    let (o, took) = touchplan(&sb, &["restart", "sim"]);
    let (stdout, err) = text(&o);
    eprintln!("touchplan restart sim ({took:?}):\n{stdout}{err}");
    assert!(o.status.success(), "{stdout}{err}");
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 2, "{stdout}");
    assert!(lines[0].contains(&format!("pid {old}")), "{stdout}");
    let new = status_pid(&sb, "sim");
    assert_ne!(new, old);
    assert!(
        lines[1].starts_with(&format!("sim is back: pid {new} ready (was pid {old})")),
        "{stdout}"
    );

    // A supervisor killed with -9 leaves its service behind: still an answer at once.
    let pid = sb.pid_of("supervisor").expect("supervisor");
    // SAFETY: killing our own child.
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    let gone = until(Duration::from_secs(10), || {
        (!sb.is_alive("supervisor")).then_some(())
    });
    assert!(gone.is_some());
    let (o, took) = touchplan(&sb, &["status"]);
    let (_, err) = text(&o);
    eprintln!("touchplan status after kill -9 of the supervisor ({took:?}): {err}");
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("no supervisor serves") && !err.contains("no answer"),
        "{err}"
    );
    assert!(took < Duration::from_secs(2), "{took:?}");
    drop(node);
}

/// The pid of a stage in `touchplan status --json`.
fn status_pid(sb: &Sandbox, stage: &str) -> u64 {
    let (o, _) = touchplan(sb, &["status", "--json"]);
    let (stdout, err) = text(&o);
    assert!(o.status.success(), "{err}");
    let v: serde_json::Value = serde_json::from_str(&stdout).expect("JSON");
    v["stages"]
        .as_array()
        .expect("stages")
        .iter()
        .find(|s| s["stage"] == stage)
        .and_then(|s| s["pid"].as_u64())
        .expect("pid")
}

#[test]
fn an_empty_namespace_records_nothing_and_that_is_an_error_and_so_is_its_report() {
    let sb = Sandbox::new("emptyrec");
    let mcap = sb.dir.join("nothing.mcap");
    let t0 = Instant::now();
    let o = sb
        .command("touchplan-record")
        .arg("--out")
        .arg(&mcap)
        .args(["--wait", "1"])
        .output()
        .expect("run touchplan-record");
    let took = t0.elapsed();
    let (stdout, err) = text(&o);
    eprintln!("touchplan-record on an empty namespace ({took:?}): {err}");
    assert_eq!(o.status.code(), Some(1), "{stdout}{err}");
    assert!(
        err.contains("nothing recorded")
            && err.contains(sb.namespace.as_str())
            && err.contains("joint_state (")
            && err.contains("service never appeared"),
        "{err}"
    );
    assert!(
        took < Duration::from_secs(60),
        "the wait is bounded: {took:?}"
    );
    // The file is finalized all the same; its report is an error naming the run.
    assert!(mcap.is_file());
    let o = sb
        .command("touchplan-report")
        .arg("--out")
        .arg(sb.dir.join("report"))
        .arg(format!("feedback={}", mcap.display()))
        .output()
        .expect("run touchplan-report");
    let (_, err) = text(&o);
    eprintln!("touchplan-report on it: {err}");
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("feedback") && err.contains("tactile/sample") && !err.contains("panicked"),
        "{err}"
    );
    assert!(!sb.dir.join("report/fig7.png").exists());
    // With --channels, a channel asked for must have data (here: none has).
    let o = sb
        .command("touchplan-record")
        .arg("--out")
        .arg(sb.dir.join("js.mcap"))
        .args(["--channels", "joint_state", "--duration", "0.5"])
        .output()
        .expect("run touchplan-record");
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("joint_state (") && !err.contains("tactile ("),
        "{err}"
    );
}

#[test]
fn a_stage_started_elsewhere_finds_its_default_configuration() {
    let mut sb = Sandbox::new("elsewhere");
    let away = sb.dir.join("elsewhere");
    std::fs::create_dir_all(&away).expect("dir");
    // Its help names the default beside the build (target/<profile>/../../config).
    let o = sb
        .command("touchplan-tactile")
        .arg("--help")
        .current_dir(&away)
        .output()
        .expect("help");
    let (stdout, _) = text(&o);
    let urdf = repo_root().join("config/robot/crops9.urdf");
    let shown = stdout
        .split("[default: ")
        .find_map(|s| s.split(']').next().filter(|p| p.ends_with("crops9.urdf")))
        .unwrap_or_else(|| panic!("no urdf default: {stdout}"));
    assert_eq!(
        std::path::Path::new(shown).canonicalize().expect("exists"),
        urdf.canonicalize().expect("urdf")
    );
    // The filter without --config, started from a directory without config/: it runs.
    let node = sb.node("test");
    let beats = topics::HEARTBEAT
        .subscriber(&node, &sb.namespace, 256)
        .expect("hb");
    let mut filter = sb.command("touchplan-filter");
    filter.current_dir(&away).env_remove("TOUCHPLAN_CONFIG");
    sb.spawn("filter", filter);
    let mut seen = BTreeMap::new();
    let ready = until(Duration::from_secs(60), || {
        beats
            .for_each(|b| {
                seen.insert(b.stage_name().to_string(), b.state);
            })
            .expect("rx");
        seen.get("filter")
            .filter(|s| {
                matches!(
                    StageState::from_code(**s),
                    Some(StageState::Ready | StageState::Running)
                )
            })
            .map(|_| ())
    });
    assert!(
        ready.is_some(),
        "the filter started elsewhere did not get ready: {seen:?}"
    );
    let st = sb.terminate("filter", Duration::from_secs(10));
    assert!(st.is_some_and(|s| s.success()), "{st:?}");
    // TOUCHPLAN_CONFIG_DIR points elsewhere: the error names the file looked for.
    let o = sb
        .command("touchplan-filter")
        .current_dir(&away)
        .env("TOUCHPLAN_CONFIG_DIR", sb.dir.join("noconfig"))
        .output()
        .expect("run");
    let (_, err) = text(&o);
    assert!(!o.status.success());
    assert!(
        err.contains(
            &sb.dir
                .join("noconfig/filter/default.toml")
                .display()
                .to_string()
        ),
        "{err}"
    );
    drop((beats, node));
}
