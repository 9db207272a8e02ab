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
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use touchplan_ipc::control::ControlServer;
use touchplan_ipc::{ControlRequest, Stage, StageState, Wake, cli::CommonArgs};
use touchplan_ipc::{monotonic_ns, topics};
use touchplan_supervisor::client;
use touchplan_supervisor::launch::Launch;
use touchplan_supervisor::notify::Notifier;
use touchplan_supervisor::power::{Refresh, Relay};
use touchplan_supervisor::watch::Watch;

#[derive(Parser)]
#[command(
    name = "touchplan",
    version,
    about = "touchplan: tactile-feedback motion planning runtime"
)]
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
    /// Restart one stage of the running pipeline; waits until the new instance runs.
    Restart {
        /// The stage's name in the launch file.
        stage: String,
        /// Seconds to wait for the new instance to run.
        #[arg(long, default_value_t = 30.0)]
        timeout: f64,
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
    let out = &mut std::io::stdout();
    let result = match &args.command {
        Cmd::Up { launch, duration } => up(&args.common, launch, *duration),
        Cmd::Status {
            watch,
            interval,
            json,
        } => {
            use std::io::IsTerminal;
            let clear = std::io::stdout().is_terminal();
            client::status(&args.common, *watch, *interval, *json, clear, out).map_err(Into::into)
        }
        Cmd::Stop { timeout } => client::stop(&args.common, *timeout, out).map_err(Into::into),
        Cmd::Restart { stage, timeout } => {
            client::restart(&args.common, stage, *timeout, out).map_err(Into::into)
        }
        Cmd::Experiment { args: rest } => {
            let exe = touchplan_supervisor::spawn::resolve("touchplan-experiment");
            // argv[0] names the command in its usage lines: `touchplan experiment`.
            let st = std::process::Command::new(&exe)
                .arg0("touchplan experiment")
                .args(rest)
                .status()
                .with_context(|| format!("running {}", exe.display()))?;
            std::process::exit(st.code().unwrap_or(1));
        }
    };
    match result {
        // The reader of our output went away (`touchplan status | head -1`): nothing failed.
        Err(e) if client::is_broken_pipe(&e) => Ok(()),
        // In JSON format the last line is JSON too.
        Err(e) if touchplan_ipc::cli::log_final_error(args.common.log_format, &e) => {
            std::process::exit(1)
        }
        r => r,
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
