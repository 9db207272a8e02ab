//! Starting a stage's process: its own process group, a parent-death signal, a clean signal
//! mask, its real-time settings, and its output (prefixed lines, a per-stage file, or inherited).

use crate::launch::{LogMode, StageSpec};
use crate::tail::Tail;
use anyhow::Context;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use touchplan_runtime::cli::{self, CommonArgs, LogFormat};

/// A stage command as an executable file: a bare name beside the running executable first (the
/// touchplan binaries are installed together), then on `PATH`; a relative path against `root`
/// (the launch file's root); an absolute path as it is. Why not, if it is not one.
pub fn resolve_in(command: &str, root: &Path) -> Result<PathBuf, String> {
    use std::os::unix::fs::PermissionsExt;
    let executable = |p: &Path| {
        std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
    };
    let p = Path::new(command);
    if p.components().count() > 1 {
        let full = root.join(p);
        return if executable(&full) {
            Ok(full)
        } else if full.exists() {
            Err(format!("{} is not an executable file", full.display()))
        } else {
            Err(format!("{} does not exist", full.display()))
        };
    }
    let beside = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(|d| d.join(command)));
    if let Some(b) = beside.as_ref().filter(|b| executable(b)) {
        return Ok(b.clone());
    }
    let path = std::env::var_os("PATH").unwrap_or_default();
    for dir in std::env::split_paths(&path) {
        let c = dir.join(command);
        if executable(&c) {
            return Ok(c);
        }
    }
    Err(format!(
        "command {command:?} not found beside {} nor on PATH",
        beside
            .as_ref()
            .and_then(|b| b.parent())
            .map_or_else(|| "touchplan".to_string(), |d| d.display().to_string())
    ))
}

/// Finds a bare command name beside the running executable first (the touchplan binaries are
/// installed together), then on `PATH`; a path is used as it is.
pub fn resolve(command: &str) -> PathBuf {
    let p = Path::new(command);
    if p.components().count() > 1 {
        return p.to_path_buf();
    }
    if let Ok(exe) = std::env::current_exe()
        && let Some(dir) = exe.parent()
    {
        let beside = dir.join(command);
        if beside.exists() {
            return beside;
        }
    }
    p.to_path_buf()
}

/// Forwards a child's output line by line into the supervisor's stderr: in human format
/// prefixed with the stage name (ANSI escapes removed unless the supervisor's stderr may be
/// coloured, [`cli::color_wanted`]); in JSON format as JSON lines with the stage's name as a
/// top-level `stage` field (a JSON object line gets the field if it has none, any other line is
/// wrapped: [`cli::json_with_stage`], [`cli::json_wrap`]). Bytes that are not UTF-8 are replaced,
/// never a reason to stop reading; the newest lines are kept in `tail` (the failure report) (the child would block on a full pipe); a supervisor stderr
/// that is gone (`touchplan up 2>&1 | head`) only drops lines.
fn forward(
    name: String,
    format: LogFormat,
    stream_name: &'static str,
    stream: impl std::io::Read + Send + 'static,
    tail: Tail,
    pid: u32,
) {
    let color = cli::color_wanted(&std::io::stderr());
    std::thread::spawn(move || {
        // A stage's output is no real-time work: the normal scheduler, whatever the watch
        // thread that starts it runs under (`watch_rt`).
        // SAFETY: the calling thread's own policy, a valid param.
        unsafe {
            let param = libc::sched_param { sched_priority: 0 };
            libc::sched_setscheduler(0, libc::SCHED_OTHER, &param);
        }
        use std::io::{BufRead, Write};
        let mut reader = std::io::BufReader::new(stream);
        let mut buf = Vec::new();
        loop {
            buf.clear();
            match reader.read_until(b'\n', &mut buf) {
                Ok(0) | Err(_) => break,
                Ok(_) => {}
            }
            let raw = String::from_utf8_lossy(&buf);
            let line = raw.trim_end_matches(['\n', '\r']);
            tail.push(pid, &cli::strip_ansi(line));
            let out = match format {
                LogFormat::Human if color => format!("{name:>9} | {line}\n"),
                LogFormat::Human => format!("{name:>9} | {}\n", cli::strip_ansi(line)),
                LogFormat::Json if line.trim().is_empty() => continue,
                LogFormat::Json => match cli::json_with_stage(line, &name) {
                    Some(json) => format!("{json}\n"),
                    None => format!("{}\n", cli::json_wrap(&name, stream_name, line)),
                },
            };
            let _ = std::io::stderr().lock().write_all(out.as_bytes());
        }
    });
}

/// Where a stage's output goes.
#[derive(Debug, Clone)]
pub enum Output {
    /// Prefixed lines in the supervisor's stderr (the newest kept for failure reports).
    Prefix(Tail),
    /// Appended to this file.
    File(PathBuf),
    /// The supervisor's own stdout/stderr.
    Inherit,
}

impl Output {
    /// From the launch file's mode.
    pub fn new(mode: LogMode, dir: &Path, stage: &str) -> Self {
        match mode {
            LogMode::Prefix => Self::Prefix(Tail::default()),
            LogMode::File => Self::File(dir.join(format!("{stage}.log"))),
            LogMode::Inherit => Self::Inherit,
        }
    }

    /// The newest lines instance `pid` printed (for a log file: the file's last lines; none
    /// for `inherit`: they went to the terminal).
    pub fn last_lines(&self, pid: u32) -> Vec<String> {
        match self {
            Self::Prefix(t) => t.lines_of(pid),
            Self::File(p) => crate::tail::file_tail(p, crate::tail::TAIL_LINES),
            Self::Inherit => Vec::new(),
        }
    }
}

/// Starts one instance of a stage in `cwd` (the launch file's root), as a warm standby
/// (`TOUCHPLAN_STANDBY=1`) if asked.
pub fn spawn_as(
    spec: &StageSpec,
    common: &CommonArgs,
    output: &Output,
    cwd: &Path,
    standby: bool,
) -> anyhow::Result<Child> {
    let program = spec
        .program
        .clone()
        .unwrap_or_else(|| resolve(&spec.command));
    let mut cmd = Command::new(program);
    cmd.current_dir(cwd);
    if standby {
        cmd.env(touchplan_runtime::STANDBY_ENV, "1");
    }
    // The clock is the launch file's (its [clock] table puts these into `spec.env`), never the
    // supervisor's own environment's.
    cmd.env_remove(touchplan_ipc::time::CLOCK_ENV)
        .env_remove(touchplan_runtime::lockstep::LOCKSTEP_ENV);
    // The stage's spin before blocking (a standby spins only once promoted).
    match spec.rt.spin_us {
        Some(us) if us > 0 => cmd.env(touchplan_runtime::waiter::SPIN_ENV, us.to_string()),
        _ => cmd.env_remove(touchplan_runtime::waiter::SPIN_ENV),
    };
    cmd.args(&spec.args)
        .env("TOUCHPLAN_NAMESPACE", &common.namespace)
        .env("TOUCHPLAN_LOG", &common.log_level)
        .env(
            "TOUCHPLAN_LOG_FORMAT",
            match common.log_format {
                LogFormat::Human => "human",
                LogFormat::Json => "json",
            },
        )
        .env("TOUCHPLAN_STAGE", &spec.name)
        // The stage's own environment last: it may override the supervisor's defaults.
        .envs(&spec.env)
        .stdin(Stdio::null());
    match output {
        Output::Prefix(_) => {
            // The stage's stderr is our pipe: its colours follow ours (a terminal, NO_COLOR),
            // unless its own `env` says.
            if !spec.env.contains_key(cli::COLOR_ENV) {
                let color = cli::color_wanted(&std::io::stderr());
                cmd.env(cli::COLOR_ENV, if color { "always" } else { "never" });
            }
            cmd.stdout(Stdio::piped()).stderr(Stdio::piped());
        }
        Output::Inherit => {}
        Output::File(path) => {
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating log directory {}", dir.display()))?;
            }
            let mut file = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(path)
                .with_context(|| format!("opening log file {}", path.display()))?;
            use std::io::Write;
            let marker = format!(
                "---- touchplan: starting stage {}{} ({}) at {:?} since boot",
                spec.name,
                if standby { " (standby)" } else { "" },
                spec.command,
                std::time::Duration::from_nanos(touchplan_ipc::monotonic_ns())
            );
            let _ = match common.log_format {
                LogFormat::Human => writeln!(file, "{marker}"),
                LogFormat::Json => writeln!(
                    file,
                    "{}",
                    cli::json_wrap(&spec.name, "supervisor", &marker)
                ),
            };
            let err = file.try_clone().context("duplicating the log file")?;
            cmd.stdout(Stdio::from(file)).stderr(Stdio::from(err));
        }
    }
    let fifo = spec.rt.fifo_priority;
    let cpus = spec.rt.cpu_affinity.clone();
    // SAFETY: only async-signal-safe calls between fork and exec (no allocation: `cpus` was
    // cloned before the fork).
    unsafe {
        cmd.pre_exec(move || {
            // Own process group (a Ctrl-C on the terminal reaches only the supervisor), die with
            // the supervisor, a clean signal mask (the supervisor blocks SIGTERM/SIGINT/SIGCHLD),
            // and the stage's real-time settings (inherited across exec).
            libc::setpgid(0, 0);
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
            if libc::getppid() == 1 {
                libc::_exit(1); // the supervisor died before the prctl
            }
            touchplan_runtime::signals::unblock_termination_signals()?;
            // The stage's own policy, never the supervisor's (which may run under SCHED_FIFO).
            let (policy, prio) = match fifo {
                Some(p) => (libc::SCHED_FIFO, i32::from(p)),
                None => (libc::SCHED_OTHER, 0),
            };
            let param = libc::sched_param {
                sched_priority: prio,
            };
            if libc::sched_setscheduler(0, policy, &param) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // The stage's own CPUs, or every CPU (not the watch thread's `watch_rt` ones).
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            if cpus.is_empty() {
                for c in 0..libc::CPU_SETSIZE as usize {
                    libc::CPU_SET(c, &mut set);
                }
            } else {
                for &c in &cpus {
                    libc::CPU_SET(c, &mut set);
                }
            }
            if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let mut child = cmd
        .spawn()
        .with_context(|| format!("starting stage {} ({})", spec.name, spec.command))?;
    let tail = match output {
        Output::Prefix(t) => t.clone(),
        _ => Tail::default(),
    };
    let pid = child.id();
    if let Some(out) = child.stdout.take() {
        forward(
            spec.name.clone(),
            common.log_format,
            "stdout",
            out,
            tail.clone(),
            pid,
        );
    }
    if let Some(err) = child.stderr.take() {
        forward(
            spec.name.clone(),
            common.log_format,
            "stderr",
            err,
            tail,
            pid,
        );
    }
    Ok(child)
}
