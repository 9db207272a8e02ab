//! `touchplan`: the supervisor and the user's entry point.
//!
//! - `touchplan up [LAUNCH]`: start the stages of the launch file in order (default
//!   `config/launch/sim.toml`), wait for each to be Ready, energize the power relay, keep it
//!   refreshed, restart stages by their policy; Ctrl-C / SIGTERM / `touchplan stop` cuts power
//!   and stops everything in reverse order.
//! - `touchplan status [--watch]`, `touchplan stop`, `touchplan restart STAGE`: asked of the
//!   running supervisor over its control service (`<ns>/supervisor/control`).
//! - `touchplan experiment ...`: runs `touchplan-experiment` (the paper's experiments).

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use touchplan_ipc::control::{ControlClient, ControlServer};
use touchplan_ipc::{ControlRequest, ControlResponse, Stage, StageState, Wake, cli::CommonArgs};
use touchplan_ipc::{monotonic_ns, topics};
use touchplan_supervisor::launch::Launch;
use touchplan_supervisor::notify::Notifier;
use touchplan_supervisor::power::{Refresh, Relay};
use touchplan_supervisor::watch::Watch;

mod topic;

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
    /// Start the pipeline of a launch file and run it until stopped.
    Up {
        /// Launch file.
        #[arg(default_value = "config/launch/sim.toml")]
        launch: PathBuf,
        /// Stop after this many seconds (0 = run until stopped).
        #[arg(long, default_value_t = 0.0)]
        duration: f64,
    },
    /// The running supervisor's table of stages.
    Status {
        /// Refresh the table every `--interval` until Ctrl-C.
        #[arg(long)]
        watch: bool,
        /// Refresh interval of `--watch` (s).
        #[arg(long, default_value_t = 0.5)]
        interval: f64,
        /// Print the table as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Cut power and stop the running pipeline (waits until the supervisor is gone).
    Stop {
        /// Seconds to wait for the supervisor to end.
        #[arg(long, default_value_t = 30.0)]
        timeout: f64,
    },
    /// Restart one stage of the running pipeline.
    Restart {
        /// The stage's name in the launch file.
        stage: String,
    },
    /// The topics of the running pipeline: `list`, `echo NAME [-n N]`, `hz NAME`, `pub NAME JSON`.
    Topic {
        #[command(subcommand)]
        cmd: topic::TopicCmd,
    },
    /// Run one of the paper's experiments (`touchplan-experiment`, e.g. `elastic-band --out DIR`).
    #[command(disable_help_flag = true)]
    Experiment {
        /// Arguments of `touchplan-experiment`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    args.common.init_logging("touchplan");
    match &args.command {
        Cmd::Up { launch, duration } => up(&args.common, launch, *duration),
        Cmd::Status {
            watch,
            interval,
            json,
        } => status(&args.common, *watch, *interval, *json),
        Cmd::Stop { timeout } => stop(&args.common, *timeout),
        Cmd::Restart { stage } => {
            let r = call(
                &args.common,
                ControlRequest::new(ControlRequest::RESTART, stage),
            )?;
            if r.ok == 0 {
                bail!("{}", r.message());
            }
            println!("{}", r.message());
            Ok(())
        }
        Cmd::Topic { cmd } => topic::run(&args.common, cmd),
        Cmd::Experiment { args: rest } => {
            let exe = touchplan_supervisor::spawn::resolve("touchplan-experiment");
            let st = std::process::Command::new(&exe)
                .args(rest)
                .status()
                .with_context(|| format!("running {}", exe.display()))?;
            std::process::exit(st.code().unwrap_or(1));
        }
    }
}

fn up(common: &CommonArgs, path: &Path, duration: f64) -> anyhow::Result<()> {
    // SIGCHLD is read from a signalfd: blocked before any thread exists (the log forwarders).
    let sigchld =
        touchplan_ipc::signals::child_exit_signalfd().context("blocking SIGCHLD for the watch")?;
    let launch = Launch::load(path)?;
    // The supervisor's own real-time settings (held until it ends); the stages reset them.
    let _rt = launch
        .rt
        .apply()
        .with_context(|| format!("{}: applying rt (the supervisor's own)", path.display()))?;
    let ns = common.namespace()?;
    let started = Instant::now();
    let mut sup = Stage::builder("supervisor")
        .namespace(ns.clone())
        .create()?;
    let control =
        ControlServer::create(sup.node(), &ns).context("serving touchplan's control service")?;
    let beats = topics::HEARTBEAT.subscriber(sup.node(), &ns, 256)?;
    let mut relay = Relay::open(&launch.power, sup.node(), &ns)?;
    let refresh =
        touchplan_ipc::PeriodicTimer::new(Duration::from_millis(launch.power.refresh_ms))?;
    let refresh_token = sup.attach(&refresh)?;
    let child_token = sup.attach_fd(sigchld.as_raw_fd())?;
    // Our own shared memory gets its pages now: a full /dev/shm is an error here, not a SIGBUS
    // of the supervisor later.
    sup.ready()
        .context("preparing the supervisor's shared memory")?;
    let mut notify = Notifier::from_env();
    let end = (duration > 0.0).then(|| Instant::now() + Duration::from_secs_f64(duration));
    // Leftovers of a crashed earlier run in this domain go before anything starts.
    let cleaned = sup.node().try_cleanup_dead_nodes();
    if cleaned.cleanups > 0 {
        tracing::info!(
            nodes = cleaned.cleanups,
            "removed dead iceoryx2 nodes of an earlier run"
        );
    }
    let mut watch = Watch::new(&launch, common);
    let mut stop_reason: Option<String> = None;
    let mut next = 0; // the next stage of the launch file to start
    let mut waiting_for: Option<usize> = None;
    let mut running = false;
    relay.refresh(false);
    loop {
        // Start in order: each must report Ready (restarted by its policy meanwhile).
        if !running && stop_reason.is_none() && watch.gave_up().is_none() {
            if let Some(i) = waiting_for
                && watch.slots[i].is_ready()
            {
                tracing::info!(stage = %watch.slots[i].spec.name, "ready");
                waiting_for = None;
            }
            if waiting_for.is_none() {
                if let Some(spec) = launch.stages.get(next) {
                    tracing::info!(stage = %spec.name, command = %spec.command, "starting");
                    waiting_for = Some(watch.start_next(&launch, spec)?);
                    next += 1;
                } else {
                    running = true;
                    watch.power_on();
                    sup.set_state(StageState::Running);
                    if watch.energize() {
                        tracing::info!("all stages ready: power on");
                    }
                    notify.ready(&format!("{} stages running", watch.slots.len()));
                }
            }
        }
        // Wait for an exit, the refresh tick, or the earliest due restart.
        let deadline = watch.next_restart().map(|t| {
            monotonic_ns() + t.saturating_duration_since(Instant::now()).as_nanos() as u64
        });
        match sup.wait(deadline)? {
            Wake::Terminate(sig) => {
                stop_reason.get_or_insert_with(|| format!("signal {sig}"));
            }
            Wake::Ready(r) => {
                if r.contains(child_token) {
                    while touchplan_ipc::signals::read_signal(&sigchld).is_some() {}
                }
                if r.contains(refresh_token) {
                    refresh.try_tick()?;
                }
            }
            Wake::Deadline => {}
        }
        // Exits first, and their immediate restarts in the same pass.
        watch.reap();
        beats.for_each(|b| watch.on_beat(b))?;
        watch.check();
        if watch.promotion_due() {
            // A standby's single-writer publishers need the dead instance's slots: remove it
            // first.
            let c = sup.node().try_cleanup_dead_nodes();
            tracing::debug!(
                nodes = c.cleanups,
                "removed dead iceoryx2 nodes before promotion"
            );
        }
        if watch.start_due() > 0 {
            // The dead instances' iceoryx2 resources, while the new ones start (a new node also
            // removes dead ones when it is created).
            let c = sup.node().try_cleanup_dead_nodes();
            if c.cleanups > 0 {
                tracing::info!(nodes = c.cleanups, "removed dead iceoryx2 nodes");
            }
        }
        watch.start_standbys(running && stop_reason.is_none());
        if let Refresh::Lapsed(gap) = relay.refresh(watch.energize()) {
            // Short: it is also the status message (96 bytes).
            watch.cut(format!(
                "refresh lapsed ({:.0} ms > {} ms timeout): relay dropped, stays off",
                gap as f64 / 1e6,
                launch.power.timeout_ms
            ));
        }
        let state = if stop_reason.is_some() {
            StageState::Stopping
        } else if !running {
            StageState::Starting
        } else if watch.latched_off().is_some() {
            StageState::Degraded
        } else {
            StageState::Running
        };
        control.poll(|req| match req.op {
            ControlRequest::STATUS => watch.status(true, "", state),
            ControlRequest::STOP => {
                stop_reason.get_or_insert_with(|| "touchplan stop".into());
                watch.status(true, "stopping", StageState::Stopping)
            }
            ControlRequest::RESTART => match watch.request_restart(req.stage_name()) {
                Ok(msg) => watch.status(true, &msg, state),
                Err(msg) => watch.status(false, &msg, state),
            },
            op => watch.status(false, &format!("unknown request {op}"), state),
        })?;
        if watch.gave_up().is_none() && stop_reason.is_none() {
            notify.watchdog();
        }
        if watch.gave_up().is_some() || stop_reason.is_some() {
            break;
        }
        if end.is_some_and(|e| Instant::now() >= e) {
            stop_reason = Some(format!("--duration {duration} s"));
            break;
        }
    }
    let why = watch
        .gave_up()
        .map(str::to_string)
        .or(stop_reason)
        .unwrap_or_default();
    tracing::info!(reason = %why, uptime_s = started.elapsed().as_secs_f64(), "stopping: power cut");
    notify.stopping(&why);
    sup.set_state(StageState::Stopping);
    relay.refresh(false);
    watch.stop_all();
    relay.refresh(false);
    drop(relay);
    drop(control);
    sup.shutdown();
    match watch.gave_up() {
        Some(msg) => bail!("{msg}"),
        None => Ok(()),
    }
}

/// How long a command waits for the supervisor's answer (it answers within its 10 ms watch).
const CALL_TIMEOUT: Duration = Duration::from_secs(5);

fn client(common: &CommonArgs) -> anyhow::Result<(touchplan_ipc::IoxNode, ControlClient)> {
    let ns = common.namespace()?;
    let node =
        touchplan_ipc::create_node("touchplan-cli", &touchplan_ipc::IoxSettings::from_env())?;
    let client = ControlClient::open(&node, &ns)?;
    Ok((node, client))
}

fn call(common: &CommonArgs, req: ControlRequest) -> anyhow::Result<ControlResponse> {
    let (_node, client) = client(common)?;
    Ok(client.call(req, CALL_TIMEOUT)?)
}

fn stop(common: &CommonArgs, timeout: f64) -> anyhow::Result<()> {
    let (_node, client) = client(common)?;
    let r = client.call(ControlRequest::new(ControlRequest::STOP, ""), CALL_TIMEOUT)?;
    let pid = r.supervisor_pid;
    println!("stopping (supervisor pid {pid})");
    let t0 = Instant::now();
    while process_alive(pid) {
        if t0.elapsed().as_secs_f64() > timeout {
            bail!("the supervisor (pid {pid}) did not end within {timeout} s");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    println!("stopped after {:.2} s", t0.elapsed().as_secs_f64());
    Ok(())
}

/// Whether a process exists and is not a zombie (an exited process its parent has not reaped
/// yet counts as gone).
fn process_alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // "pid (comm) S ...": the state follows the last ')'.
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X"),
        Err(_) => false,
    }
}

fn print_table(r: &ControlResponse, json: bool) {
    if json {
        let stages: Vec<String> = r
            .stages()
            .iter()
            .map(|s| {
                format!(
                    "{{\"stage\":{:?},\"state\":{:?},\"pid\":{},\"restarts\":{},\"cycles\":{},\"deadline_misses\":{},\"worst_compute_us\":{:.1},\"uptime_s\":{:.3},\"error_code\":{},\"last_error\":{:?}}}",
                    s.stage_name(),
                    state_name(s.pid, s.state),
                    s.pid,
                    s.restarts,
                    s.cycles,
                    s.deadline_misses,
                    s.worst_compute_ns as f64 / 1e3,
                    s.uptime_ns as f64 / 1e9,
                    s.error_code,
                    s.last_error()
                )
            })
            .collect();
        println!(
            "{{\"supervisor_pid\":{},\"state\":{:?},\"energized\":{},\"uptime_s\":{:.3},\"message\":{:?},\"stages\":[{}]}}",
            r.supervisor_pid,
            state_name(r.supervisor_pid, r.state),
            r.energized != 0,
            r.uptime_ns as f64 / 1e9,
            r.message(),
            stages.join(",")
        );
        return;
    }
    println!(
        "supervisor pid {}  {}  power {}{}",
        r.supervisor_pid,
        state_name(r.supervisor_pid, r.state),
        if r.energized != 0 { "ON" } else { "off" },
        if r.message().is_empty() {
            String::new()
        } else {
            format!("  ({})", r.message())
        }
    );
    println!(
        "{:<12} {:<9} {:>8} {:>8} {:>10} {:>8} {:>10} {:>6}  last note",
        "stage", "state", "pid", "restarts", "cycles", "misses", "worst us", "error"
    );
    for s in r.stages() {
        println!(
            "{:<12} {:<9} {:>8} {:>8} {:>10} {:>8} {:>10.1} {:>6}  {}",
            s.stage_name(),
            state_name(s.pid, s.state),
            s.pid,
            s.restarts,
            s.cycles,
            s.deadline_misses,
            s.worst_compute_ns as f64 / 1e3,
            s.error_code,
            s.last_error()
        );
    }
}

fn state_name(pid: u32, code: u32) -> &'static str {
    if pid == 0 {
        return "stopped";
    }
    StageState::from_code(code).map_or("?", StageState::as_str)
}

fn status(common: &CommonArgs, watch: bool, interval: f64, json: bool) -> anyhow::Result<()> {
    let (_node, client) = client(common)?;
    let ask = || {
        client.call(
            ControlRequest::new(ControlRequest::STATUS, ""),
            Duration::from_secs(2),
        )
    };
    if !watch {
        print_table(&ask()?, json);
        return Ok(());
    }
    touchplan_ipc::signals::block_termination_signals()?;
    let sig = touchplan_ipc::signals::termination_signalfd()?;
    loop {
        let r = ask()?;
        if !json {
            print!("\x1b[2J\x1b[H"); // clear the terminal
        }
        print_table(&r, json);
        let t0 = Instant::now();
        while t0.elapsed().as_secs_f64() < interval {
            if touchplan_ipc::signals::read_signal(&sig).is_some() {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}
