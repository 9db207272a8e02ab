//! Bad configuration, end to end, with the real binaries: every stage binary and `touchplan up`
//! given a missing file, a file with an unknown key, a broken robot model, or impossible
//! parameters exits non-zero (not by a panic or a signal) within a timeout, says on stderr which
//! file, which key and why, and starts nothing: no process of the sandbox is left and no
//! iceoryx2 file of the sandbox exists (root directory or `/dev/shm` with the sandbox prefix).
//!
//! Each case is one table row: binary, arguments, the files to write into the sandbox, and the
//! substrings stderr must contain. Paths written into the sandbox are absolute; every binary runs
//! from the repository root (the shipped relative paths resolve there).

use std::path::PathBuf;
use std::process::Stdio;
use std::time::{Duration, Instant};
use touchplan_tests::{Sandbox, repo_root};

/// How long a binary may take to refuse a bad configuration (generous: a loaded 2-core VM).
const TIMEOUT: Duration = Duration::from_secs(60);

fn shipped(rel: &str) -> String {
    std::fs::read_to_string(repo_root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// `text` with the first `from` replaced by `to` (which must be there).
fn edit(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "{from:?} not in the shipped file");
    text.replacen(from, to, 1)
}

/// The shipped robot model with joint3's velocity limit made NaN.
fn broken_urdf() -> String {
    let urdf = shipped("config/robot/crops9.urdf");
    let at = urdf.find("<joint name=\"joint3\"").expect("joint3");
    let (head, tail) = urdf.split_at(at);
    format!(
        "{head}{}",
        edit(tail, "velocity=\"1.5\"", "velocity=\"nan\"")
    )
}

/// Every process whose environment carries this sandbox's namespace.
fn sandbox_processes(sb: &Sandbox) -> Vec<(u32, String)> {
    let needle = format!("TOUCHPLAN_NAMESPACE={}\0", sb.namespace.as_str());
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in rd.filter_map(Result::ok) {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
            continue;
        };
        let Ok(env) = std::fs::read(e.path().join("environ")) else {
            continue;
        };
        if env.windows(needle.len()).any(|w| w == needle.as_bytes()) {
            let cmd = std::fs::read_to_string(e.path().join("cmdline"))
                .unwrap_or_default()
                .replace('\0', " ");
            out.push((pid, cmd));
        }
    }
    out
}

/// iceoryx2 files of the sandbox, except the per-domain node counter (see `leftovers`).
fn iox_files(sb: &Sandbox) -> Vec<PathBuf> {
    sb.leftovers()
}

struct Case {
    /// What is wrong (for the messages).
    what: &'static str,
    binary: &'static str,
    /// Arguments; `{dir}` is replaced by the sandbox directory.
    args: Vec<String>,
    /// Files to write into the sandbox directory: (name, content); `{DIR}` in the content is
    /// replaced by the sandbox directory.
    files: Vec<(&'static str, String)>,
    /// Substrings stderr must contain; `{dir}` is replaced by the sandbox directory.
    want: Vec<&'static str>,
}

fn case(
    what: &'static str,
    binary: &'static str,
    args: &[&str],
    files: Vec<(&'static str, String)>,
    want: &[&'static str],
) -> Case {
    Case {
        what,
        binary,
        args: args.iter().map(|s| s.to_string()).collect(),
        files,
        want: want.to_vec(),
    }
}

/// Runs one case; returns a description of every way it failed (empty = passed).
fn run(c: &Case) -> Vec<String> {
    let sb = Sandbox::new("badcfg");
    let dir = sb.dir.display().to_string();
    for (name, text) in &c.files {
        std::fs::write(sb.dir.join(name), text.replace("{DIR}", &dir)).expect("write case file");
    }
    let args: Vec<String> = c.args.iter().map(|a| a.replace("{dir}", &dir)).collect();
    let err_path = sb.dir.join("stderr.txt");
    let mut cmd = sb.command(c.binary);
    cmd.args(&args)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&err_path).expect("stderr file"));
    let t0 = Instant::now();
    let mut child = cmd.spawn().unwrap_or_else(|e| panic!("{}: {e}", c.binary));
    let status = loop {
        if let Ok(Some(st)) = child.try_wait() {
            break Some(st);
        }
        if t0.elapsed() > TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let took = t0.elapsed();
    let stderr = std::fs::read_to_string(&err_path).unwrap_or_default();
    let label = format!("{} {} ({})", c.binary, args.join(" "), c.what);
    let mut fails = Vec::new();
    match status {
        None => fails.push(format!("did not exit within {TIMEOUT:?}")),
        Some(st) if st.success() => fails.push("exited 0".into()),
        Some(st) if st.code().is_none() => fails.push(format!("killed by a signal: {st:?}")),
        Some(st) if st.code() == Some(101) || stderr.contains("panicked") => {
            fails.push(format!("panicked ({st:?})"))
        }
        Some(_) => {}
    }
    for w in &c.want {
        let w = w.replace("{dir}", &dir);
        if !stderr.contains(&w) {
            fails.push(format!("stderr lacks {w:?}"));
        }
    }
    // Nothing was started, nothing is left.
    std::thread::sleep(Duration::from_millis(50));
    let procs = sandbox_processes(&sb);
    if !procs.is_empty() {
        fails.push(format!("processes left: {procs:?}"));
    }
    let files = iox_files(&sb);
    if !files.is_empty() {
        fails.push(format!("iceoryx2 files left: {files:?}"));
    }
    eprintln!(
        "[{}] {label}: exit {:?} after {took:.2?}\n    stderr: {}",
        if fails.is_empty() { "ok" } else { "FAIL" },
        status.and_then(|s| s.code()),
        stderr.trim().replace('\n', "\n            ")
    );
    fails
        .into_iter()
        .map(|f| format!("{label}: {f}\n    stderr was: {}", stderr.trim()))
        .collect()
}

fn run_all(cases: &[Case]) {
    let fails: Vec<String> = cases.iter().flat_map(run).collect();
    assert!(fails.is_empty(), "\n{}", fails.join("\n"));
}

const MISSING: &str = "/nonexistent/touchplan/missing.toml";

#[test]
fn sim() {
    let cfg = shipped("config/sim/default.toml");
    run_all(&[
        case(
            "missing file",
            "touchplan-sim",
            &["--config", MISSING],
            vec![],
            &[MISSING, "No such file"],
        ),
        case(
            "unknown key",
            "touchplan-sim",
            &["--config", "{dir}/sim.toml"],
            vec![("sim.toml", format!("bogus_key = 1\n{cfg}"))],
            &["{dir}/sim.toml", "bogus_key", "unknown field"],
        ),
        case(
            "broken URDF",
            "touchplan-sim",
            &["--config", "{dir}/sim.toml"],
            vec![
                (
                    "sim.toml",
                    edit(
                        &cfg,
                        "robot = \"config/robot/crops9.urdf\"",
                        "robot = \"{DIR}/broken.urdf\"",
                    ),
                ),
                ("broken.urdf", broken_urdf()),
            ],
            &["{dir}/broken.urdf", "joint3", "velocity"],
        ),
        case(
            "negative time constant",
            "touchplan-sim",
            &["--config", "{dir}/sim.toml"],
            vec![("sim.toml", edit(&cfg, "tau_ms = 10.0", "tau_ms = -10.0"))],
            &["{dir}/sim.toml", "drive.tau_ms", "must be"],
        ),
    ]);
}

#[test]
fn ethercat() {
    let cfg = shipped("config/ethercat/sim.toml");
    let drives = shipped("config/ethercat/drives.toml");
    run_all(&[
        case(
            "missing file",
            "touchplan-ethercat",
            &["--config", MISSING],
            vec![],
            &[MISSING, "No such file"],
        ),
        case(
            "unknown key",
            "touchplan-ethercat",
            &["--config", "{dir}/ec.toml"],
            vec![(
                "ec.toml",
                edit(&cfg, "[sim]", "[sim]\nanswer_timout_us = 5"),
            )],
            &["{dir}/ec.toml", "answer_timout_us", "unknown field"],
        ),
        case(
            "broken URDF",
            "touchplan-ethercat",
            &["--config", "{dir}/ec.toml"],
            vec![
                (
                    "ec.toml",
                    edit(
                        &cfg,
                        "urdf = \"config/robot/crops9.urdf\"",
                        "urdf = \"{DIR}/broken.urdf\"",
                    ),
                ),
                ("broken.urdf", broken_urdf()),
            ],
            &[
                "{dir}/ec.toml",
                "robot.urdf",
                "{dir}/broken.urdf",
                "joint3",
                "velocity",
            ],
        ),
        case(
            "negative hold ramp",
            "touchplan-ethercat",
            &["--config", "{dir}/ec.toml"],
            vec![(
                "ec.toml",
                edit(&cfg, "hold_ramp_s = 0.1", "hold_ramp_s = -0.1"),
            )],
            &["{dir}/ec.toml", "hold_ramp_s", "must be"],
        ),
        case(
            "negative counts per unit in the drive table",
            "touchplan-ethercat",
            &["--config", "{dir}/ec.toml"],
            vec![
                (
                    "ec.toml",
                    edit(
                        &cfg,
                        "drives = \"config/ethercat/drives.toml\"",
                        "drives = \"{DIR}/drives.toml\"",
                    ),
                ),
                (
                    "drives.toml",
                    edit(&drives, "counts_per_unit = ", "counts_per_unit = -1.0 #"),
                ),
            ],
            &["{dir}/drives.toml", "drive[0].counts_per_unit", "must be"],
        ),
    ]);
}

#[test]
fn tactile() {
    let cfg = shipped("config/tactile/link4.toml");
    run_all(&[
        case(
            "missing file",
            "touchplan-tactile",
            &["--source", "sim", "--config", MISSING],
            vec![],
            &[MISSING, "No such file"],
        ),
        case(
            "unknown key",
            "touchplan-tactile",
            &["--source", "sim", "--config", "{dir}/link4.toml"],
            vec![("link4.toml", edit(&cfg, "[adc]", "[adc]\nbitz = 12"))],
            &["{dir}/link4.toml", "bitz", "unknown field"],
        ),
        case(
            "broken URDF",
            "touchplan-tactile",
            &[
                "--source",
                "sim",
                "--config",
                "config/tactile/link4.toml",
                "--urdf",
                "{dir}/broken.urdf",
            ],
            vec![("broken.urdf", broken_urdf())],
            &["{dir}/broken.urdf", "joint3", "velocity"],
        ),
        case(
            "negative sensor range",
            "touchplan-tactile",
            &["--source", "sim", "--config", "{dir}/link4.toml"],
            vec![(
                "link4.toml",
                edit(&cfg, "range_n = 20.0", "range_n = -20.0"),
            )],
            &["{dir}/link4.toml", "sensor.range_n"],
        ),
    ]);
}

#[test]
fn filter() {
    let cfg = shipped("config/filter/default.toml");
    run_all(&[
        case(
            "missing file",
            "touchplan-filter",
            &["--config", MISSING],
            vec![],
            &[MISSING, "No such file"],
        ),
        case(
            "unknown key",
            "touchplan-filter",
            &["--config", "{dir}/f.toml"],
            vec![("f.toml", edit(&cfg, "order = 8", "order = 8\nordr = 4"))],
            &["{dir}/f.toml", "ordr", "unknown field"],
        ),
        case(
            "filter order 0",
            "touchplan-filter",
            &["--config", "{dir}/f.toml"],
            vec![("f.toml", edit(&cfg, "order = 8", "order = 0"))],
            &["{dir}/f.toml", "filter.order", "must be 1..=16"],
        ),
        case(
            "cutoff above Nyquist",
            "touchplan-filter",
            &["--config", "{dir}/f.toml"],
            vec![(
                "f.toml",
                edit(&cfg, "cutoff_hz = 10.0", "cutoff_hz = 600.0"),
            )],
            &["{dir}/f.toml", "filter.cutoff_hz"],
        ),
    ]);
}

#[test]
fn planner() {
    let cfg = shipped("config/planner/default.toml");
    run_all(&[
        case(
            "missing file",
            "touchplan-planner",
            &["--config", MISSING],
            vec![],
            &[MISSING, "No such file"],
        ),
        case(
            "unknown key",
            "touchplan-planner",
            &["--config", "{dir}/p.toml"],
            vec![("p.toml", edit(&cfg, "[rmrc]", "[rmrc]\ngamma = 1.0"))],
            &["{dir}/p.toml", "gamma", "unknown field"],
        ),
        case(
            "broken URDF",
            "touchplan-planner",
            &[
                "--config",
                "config/planner/default.toml",
                "--urdf",
                "{dir}/broken.urdf",
            ],
            vec![("broken.urdf", broken_urdf())],
            &["{dir}/broken.urdf", "joint3", "velocity"],
        ),
        case(
            "negative time constant T",
            "touchplan-planner",
            &["--config", "{dir}/p.toml"],
            vec![(
                "p.toml",
                edit(&cfg, "time_constant = 0.1837", "time_constant = -0.1837"),
            )],
            &["{dir}/p.toml", "contact.time_constant", "must be positive"],
        ),
        case(
            "negative stiffness",
            "touchplan-planner",
            &["--config", "{dir}/p.toml"],
            vec![(
                "p.toml",
                edit(&cfg, "stiffness = 60.0", "stiffness = -60.0"),
            )],
            &["{dir}/p.toml", "contact.stiffness", "must be positive"],
        ),
    ]);
}

#[test]
fn touchplan_up() {
    let launch = touchplan_tests::shipped_launch("config/launch/sim.toml");
    run_all(&[
        case(
            "missing launch file",
            "touchplan",
            &["up", MISSING],
            vec![],
            &[MISSING, "No such file"],
        ),
        case(
            "unknown key",
            "touchplan",
            &["up", "{dir}/l.toml"],
            vec![(
                "l.toml",
                edit(&launch, "critical = true", "critical = true\nretries = 3"),
            )],
            &["{dir}/l.toml", "stage[0]", "retries", "unknown field"],
        ),
        case(
            "unknown top-level key",
            "touchplan",
            &["up", "{dir}/l.toml"],
            vec![("l.toml", format!("speed = 2\n{launch}"))],
            &["{dir}/l.toml", "speed", "unknown field"],
        ),
        case(
            "a stage without command",
            "touchplan",
            &["up", "{dir}/l.toml"],
            vec![(
                "l.toml",
                edit(&launch, "command = \"touchplan-filter\"\n", ""),
            )],
            &["{dir}/l.toml", "stage[3]", "command"],
        ),
        case(
            "an empty command",
            "touchplan",
            &["up", "{dir}/l.toml"],
            vec![(
                "l.toml",
                edit(&launch, "command = \"touchplan-filter\"", "command = \"\""),
            )],
            &["{dir}/l.toml", "stage[3].command"],
        ),
        case(
            "duplicate stage names",
            "touchplan",
            &["up", "{dir}/l.toml"],
            vec![(
                "l.toml",
                edit(&launch, "name = \"filter\"", "name = \"tactile\""),
            )],
            &["{dir}/l.toml", "stage[3].name", "unique"],
        ),
        case(
            "power timeout not above refresh",
            "touchplan",
            &["up", "{dir}/l.toml"],
            vec![(
                "l.toml",
                edit(&launch, "timeout_ms = 100", "timeout_ms = 5"),
            )],
            &["{dir}/l.toml", "power.timeout_ms"],
        ),
        case(
            "syntax error",
            "touchplan",
            &["up", "{dir}/l.toml"],
            vec![("l.toml", edit(&launch, "[[stage]]", "[[stage]"))],
            &["{dir}/l.toml", "line"],
        ),
        // Found before anything starts (not when that stage's turn comes).
        case(
            "a stage command that does not exist",
            "touchplan",
            &["up", "{dir}/l.toml"],
            vec![(
                "l.toml",
                edit(
                    &launch,
                    "command = \"touchplan-filter\"",
                    "command = \"touchplan-no-such-filter\"",
                ),
            )],
            &[
                "{dir}/l.toml",
                "stage[3].command",
                "stage filter",
                "touchplan-no-such-filter",
                "not found",
            ],
        ),
        case(
            "a configuration file that does not exist",
            "touchplan",
            &["up", "{dir}/l.toml"],
            vec![(
                "l.toml",
                edit(
                    &launch,
                    "\"config/filter/default.toml\"",
                    "\"config/filter/no-such.toml\"",
                ),
            )],
            &[
                "{dir}/l.toml",
                "stage[3].args[1]",
                "stage filter",
                "no-such.toml",
            ],
        ),
        // The filter starts, finds its configuration wrong and exits with EX_CONFIG (78): not
        // retried, the start stops at once and the stages already started end cleanly.
        case(
            "a stage that exits with a configuration error",
            "touchplan",
            &["up", "{dir}/l.toml"],
            vec![
                (
                    "l.toml",
                    edit(
                        &launch,
                        "\"config/filter/default.toml\"",
                        "\"{DIR}/f.toml\"",
                    ),
                ),
                (
                    "f.toml",
                    format!(
                        "bogus_filter_key = 1\n{}",
                        shipped("config/filter/default.toml")
                    ),
                ),
            ],
            &[
                "stage filter cannot start: configuration error (exit 78); not retried",
                "bogus_filter_key",
            ],
        ),
    ]);
}
