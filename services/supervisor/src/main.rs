//! `touchplan`: the supervisor and the user's entry point.
//!
//! - `touchplan up [LAUNCH]`: start the stages of the launch file in order (default
//!   `config/launch/sim.toml`), wait for each to be Ready, energize the power relay, keep it
//!   refreshed, restart a stage that exits; Ctrl-C / SIGTERM cuts power and stops everything in
//!   reverse order.
//! - `touchplan status`: the stages' heartbeats as a table.

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use std::collections::HashMap;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use touchplan_ipc::{Heartbeat, PowerCommand, Stage, StageState, Wake, cli::CommonArgs, topics};
use touchplan_supervisor::launch::{Launch, StageSpec};
use touchplan_supervisor::policy::{Decision, Ending, RestartTracker};

#[derive(Parser)]
#[command(version, about = "touchplan: tactile-feedback motion planning runtime")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Start the pipeline of a launch file and run it until Ctrl-C / SIGTERM.
    Up {
        /// Launch file.
        #[arg(default_value = "config/launch/sim.toml")]
        launch: PathBuf,
        /// Stop after this many seconds (0 = run until stopped).
        #[arg(long, default_value_t = 0.0)]
        duration: f64,
    },
    /// Show the stages' heartbeats.
    Status,
}

/// One stage of the launch file and its current instance.
struct Slot {
    spec: StageSpec,
    child: Option<Child>,
    pid: u32,
    started: Instant,
    last_beat: Option<Instant>,
    state: Option<StageState>,
    tracker: RestartTracker,
    restart_at: Option<Instant>,
}

impl Slot {
    fn new(spec: &StageSpec) -> Self {
        Self {
            spec: spec.clone(),
            child: None,
            pid: 0,
            started: Instant::now(),
            last_beat: None,
            state: None,
            tracker: RestartTracker::new(spec),
            restart_at: None,
        }
    }

    fn start(&mut self, common: &CommonArgs) -> anyhow::Result<()> {
        let child = spawn(&self.spec, common)?;
        self.pid = child.id();
        self.child = Some(child);
        self.started = Instant::now();
        self.last_beat = None;
        self.state = None;
        self.restart_at = None;
        Ok(())
    }

    fn is_ready(&self) -> bool {
        self.child.is_some()
            && matches!(
                self.state,
                Some(StageState::Ready | StageState::Running | StageState::Degraded)
            )
    }

    /// SIGKILL to the stage's process group, then reap it.
    fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            // SAFETY: signalling our own child's process group.
            unsafe { libc::kill(-(c.id() as i32), libc::SIGKILL) };
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn resolve(command: &str) -> PathBuf {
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

/// Forwards a child's output line by line, prefixed with the stage name.
fn forward(name: String, stream: impl std::io::Read + Send + 'static) {
    std::thread::spawn(move || {
        use std::io::BufRead;
        let reader = std::io::BufReader::new(stream);
        for line in reader.lines().map_while(Result::ok) {
            eprintln!("{name:>9} | {line}");
        }
    });
}

fn spawn(spec: &StageSpec, common: &CommonArgs) -> anyhow::Result<Child> {
    let mut cmd = Command::new(resolve(&spec.command));
    cmd.args(&spec.args)
        .envs(&spec.env)
        .env("TOUCHPLAN_NAMESPACE", &common.namespace)
        .env("TOUCHPLAN_LOG", &common.log_level)
        .env(
            "TOUCHPLAN_LOG_FORMAT",
            match common.log_format {
                touchplan_ipc::cli::LogFormat::Human => "human",
                touchplan_ipc::cli::LogFormat::Json => "json",
            },
        )
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let fifo = spec.rt.fifo_priority;
    let cpus = spec.rt.cpu_affinity.clone();
    // SAFETY: only async-signal-safe calls between fork and exec (no allocation: `cpus` was
    // cloned before the fork).
    unsafe {
        cmd.pre_exec(move || {
            // Own process group (a Ctrl-C on the terminal reaches only the supervisor), die with
            // the supervisor, a clean signal mask (the supervisor blocks SIGTERM/SIGINT), and the
            // stage's real-time settings (inherited across exec).
            libc::setpgid(0, 0);
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
            if libc::getppid() == 1 {
                libc::_exit(1); // the supervisor died before the prctl
            }
            touchplan_ipc::signals::unblock_termination_signals()?;
            if let Some(p) = fifo {
                let param = libc::sched_param {
                    sched_priority: i32::from(p),
                };
                if libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
            }
            if !cpus.is_empty() {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                for &c in &cpus {
                    libc::CPU_SET(c, &mut set);
                }
                if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
            }
            Ok(())
        });
    }
    let mut child = cmd
        .spawn()
        .with_context(|| format!("starting stage {} ({})", spec.name, spec.command))?;
    if let Some(out) = child.stdout.take() {
        forward(spec.name.clone(), out);
    }
    if let Some(err) = child.stderr.take() {
        forward(spec.name.clone(), err);
    }
    Ok(child)
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    args.common.init_logging("touchplan");
    match &args.command {
        Cmd::Up { launch, duration } => up(&args.common, launch, *duration),
        Cmd::Status => status(&args.common),
    }
}

/// The watch: exits, silent heartbeats and reported faults, with restarts by policy.
struct Watch {
    slots: Vec<Slot>,
    energize: bool,
    power_latched_off: bool,
    gave_up: Option<String>,
}

impl Watch {
    fn on_beat(&mut self, b: &Heartbeat) {
        if let Some(s) = self
            .slots
            .iter_mut()
            .find(|s| s.child.is_some() && s.pid == b.pid)
        {
            s.last_beat = Some(Instant::now());
            s.state = StageState::from_code(b.state);
        }
    }

    fn fail(&mut self, i: usize, ending: Ending, why: &str) {
        let now = Instant::now();
        let s = &mut self.slots[i];
        if s.spec.critical {
            if !self.power_latched_off {
                tracing::error!(stage = %s.spec.name, "critical stage failed ({why}): power cut");
            }
            self.power_latched_off = true;
            self.energize = false;
        }
        match s.tracker.on_end(ending, now) {
            Decision::Restart(d) => {
                tracing::warn!(stage = %s.spec.name, %why, restart_in_ms = d.as_millis() as u64,
                    restarts = s.tracker.total(), "restarting");
                s.restart_at = Some(now + d);
            }
            Decision::Leave => {
                tracing::info!(stage = %s.spec.name, %why, "ended; not restarted (policy)")
            }
            Decision::GiveUp => {
                let msg = format!(
                    "stage {} failed again ({why}) after {} restarts within {} s: giving up, power cut",
                    s.spec.name, s.spec.max_restarts, s.spec.restart_window_s
                );
                tracing::error!("{msg}");
                self.energize = false;
                self.power_latched_off = true;
                self.gave_up = Some(msg);
            }
        }
    }

    /// One look at every stage: reap exits, kill the silent and the faulted, start the due.
    fn tick(&mut self, node: &touchplan_ipc::IoxNode, common: &CommonArgs) {
        let now = Instant::now();
        for i in 0..self.slots.len() {
            let s = &mut self.slots[i];
            if let Some(c) = s.child.as_mut() {
                if let Ok(Some(st)) = c.try_wait() {
                    s.child = None;
                    let ending = if st.success() {
                        Ending::Clean
                    } else {
                        Ending::Failure
                    };
                    let why = format!("exited: {st}");
                    self.fail(i, ending, &why);
                    continue;
                }
                let hb = Duration::from_millis(s.spec.heartbeat_timeout_ms);
                let start_grace = Duration::from_secs_f64(s.spec.start_timeout_s);
                let silent = match s.last_beat {
                    Some(t) => now.duration_since(t) > hb,
                    None => now.duration_since(s.started) > start_grace,
                };
                if silent {
                    s.kill();
                    let why = format!(
                        "heartbeat silent for more than {} ms",
                        s.spec.heartbeat_timeout_ms
                    );
                    self.fail(i, Ending::Failure, &why);
                    continue;
                }
                if s.state == Some(StageState::Fault) {
                    s.kill();
                    self.fail(i, Ending::Failure, "reported Fault");
                    continue;
                }
            } else if s.restart_at.is_some_and(|t| t <= now) {
                // The dead instance's iceoryx2 resources go first, so the new one starts clean.
                let cleaned = node.try_cleanup_dead_nodes();
                if let Err(e) = s.start(common) {
                    tracing::error!("{e:#}");
                    s.restart_at = Some(now + Duration::from_millis(100));
                } else {
                    tracing::info!(stage = %s.spec.name, pid = s.pid, dead_nodes_cleaned = cleaned.cleanups, "restarted");
                }
            }
        }
    }
}

fn up(common: &CommonArgs, path: &Path, duration: f64) -> anyhow::Result<()> {
    let launch = Launch::load(path)?;
    let ns = common.namespace()?;
    let mut sup = Stage::builder("supervisor")
        .namespace(ns.clone())
        .create()?;
    let beats = topics::HEARTBEAT.subscriber(sup.node(), &ns, 256)?;
    let mut power = topics::POWER_COMMAND.publisher(sup.node(), &ns)?;
    let refresh =
        touchplan_ipc::PeriodicTimer::new(Duration::from_millis(launch.power.refresh_ms))?;
    let refresh_token = sup.attach(&refresh)?;
    let timeout_ns = launch.power.timeout_ms * 1_000_000;
    let end = (duration > 0.0).then(|| Instant::now() + Duration::from_secs_f64(duration));
    let send_power = |on: bool, power: &mut touchplan_ipc::Publisher<PowerCommand>| {
        let _ = power.send(PowerCommand {
            energize: u32::from(on),
            timeout_ns,
            ..Default::default()
        });
    };
    // Leftovers of a crashed earlier run in this domain go before anything starts.
    let cleaned = sup.node().try_cleanup_dead_nodes();
    if cleaned.cleanups > 0 {
        tracing::info!(
            nodes = cleaned.cleanups,
            "removed dead iceoryx2 nodes of an earlier run"
        );
    }
    let mut watch = Watch {
        slots: Vec::new(),
        energize: false,
        power_latched_off: false,
        gave_up: None,
    };
    let mut stopping = false;
    // Start in order; each must report Ready (restarted by its policy if it dies meanwhile).
    'start: for spec in &launch.stages {
        tracing::info!(stage = %spec.name, command = %spec.command, "starting");
        let mut slot = Slot::new(spec);
        slot.start(common)?;
        watch.slots.push(slot);
        let i = watch.slots.len() - 1;
        loop {
            match sup.wait(None)? {
                Wake::Terminate(_) => {
                    stopping = true;
                    break 'start;
                }
                Wake::Ready(r) if r.contains(refresh_token) => {
                    refresh.try_tick()?;
                }
                _ => {}
            }
            send_power(false, &mut power);
            beats.for_each(|b| watch.on_beat(b))?;
            watch.tick(sup.node(), common);
            if watch.gave_up.is_some() {
                break 'start;
            }
            if watch.slots[i].is_ready() {
                break;
            }
        }
        tracing::info!(stage = %spec.name, "ready");
    }
    if !stopping && watch.gave_up.is_none() {
        watch.energize = true;
        sup.set_state(StageState::Running);
        tracing::info!("all stages ready: power on");
        loop {
            match sup.wait(None)? {
                Wake::Terminate(sig) => {
                    tracing::info!(sig, "stopping");
                    break;
                }
                Wake::Ready(r) if r.contains(refresh_token) => {
                    refresh.try_tick()?;
                }
                _ => {}
            }
            beats.for_each(|b| watch.on_beat(b))?;
            watch.tick(sup.node(), common);
            send_power(watch.energize, &mut power);
            if watch.gave_up.is_some() || end.is_some_and(|e| Instant::now() >= e) {
                break;
            }
        }
    }
    send_power(false, &mut power);
    stop_all(&mut watch.slots);
    sup.shutdown();
    match watch.gave_up {
        Some(msg) => bail!("{msg}"),
        None => Ok(()),
    }
}

/// SIGTERM in reverse order, SIGKILL after 2 s.
fn stop_all(slots: &mut [Slot]) {
    for s in slots.iter_mut().rev() {
        let Some(child) = s.child.as_mut() else {
            continue;
        };
        // SAFETY: signalling our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let t0 = Instant::now();
        loop {
            match child.try_wait() {
                Ok(Some(st)) => {
                    tracing::info!(stage = %s.spec.name, status = %st, "stopped");
                    s.child = None;
                    break;
                }
                Ok(None) if t0.elapsed() < Duration::from_secs(2) => {
                    std::thread::sleep(Duration::from_millis(2));
                }
                _ => {
                    tracing::warn!(stage = %s.spec.name, "no exit after SIGTERM: SIGKILL");
                    s.kill();
                    break;
                }
            }
        }
    }
}

fn status(common: &CommonArgs) -> anyhow::Result<()> {
    let ns = common.namespace()?;
    let settings = touchplan_ipc::IoxSettings::from_env();
    let node = touchplan_ipc::create_node("status", &settings)?;
    let beats = topics::HEARTBEAT.subscriber(&node, &ns, 256)?;
    let mut last: HashMap<String, Heartbeat> = HashMap::new();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(100) {
        beats.for_each(|b| {
            last.insert(b.stage_name().to_string(), *b);
        })?;
        std::thread::sleep(Duration::from_millis(5));
    }
    println!(
        "{:<12} {:<9} {:>8} {:>10} {:>8} {:>12} {:>6}",
        "stage", "state", "pid", "cycles", "misses", "worst us", "error"
    );
    let mut names: Vec<_> = last.keys().cloned().collect();
    names.sort();
    for n in names {
        let b = &last[&n];
        println!(
            "{:<12} {:<9} {:>8} {:>10} {:>8} {:>12.1} {:>6}",
            n,
            StageState::from_code(b.state).map_or("?", StageState::as_str),
            b.pid,
            b.cycles,
            b.deadline_misses,
            b.worst_compute_ns as f64 / 1e3,
            b.error_code
        );
    }
    if last.is_empty() {
        println!("(no stage is sending heartbeats in namespace {ns})");
    }
    Ok(())
}
