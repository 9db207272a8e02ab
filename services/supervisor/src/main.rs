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
use std::process::{Child, Command};
use std::time::{Duration, Instant};
use touchplan_ipc::{
    Heartbeat, PowerCommand, Stage, StageState, Wake, cli::CommonArgs, monotonic_ns, topics,
};
use touchplan_supervisor::launch::{Launch, StageSpec};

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

struct Running {
    spec: StageSpec,
    child: Child,
    restarts: u32,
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
        );
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            // Own process group (a Ctrl-C on the terminal reaches only the supervisor), die with
            // the supervisor, and a clean signal mask (the supervisor blocks SIGTERM/SIGINT).
            libc::setpgid(0, 0);
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            touchplan_ipc::signals::unblock_termination_signals()?;
            Ok(())
        });
    }
    cmd.spawn()
        .with_context(|| format!("starting stage {} ({})", spec.name, spec.command))
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    args.common.init_logging("touchplan");
    match &args.command {
        Cmd::Up { launch, duration } => up(&args.common, launch, *duration),
        Cmd::Status => status(&args.common),
    }
}

fn up(common: &CommonArgs, path: &Path, duration: f64) -> anyhow::Result<()> {
    let launch = Launch::load(path)?;
    let ns = common.namespace()?;
    let mut sup = Stage::builder("supervisor")
        .namespace(ns.clone())
        .create()?;
    let node = sup.node();
    let beats = topics::HEARTBEAT.subscriber(node, &ns, 256)?;
    let mut power = topics::POWER_COMMAND.publisher(node, &ns)?;
    let refresh =
        touchplan_ipc::PeriodicTimer::new(Duration::from_millis(launch.power.refresh_ms))?;
    let refresh_token = sup.attach(&refresh)?;
    let mut last: HashMap<String, Heartbeat> = HashMap::new();
    let mut running: Vec<Running> = Vec::new();
    let timeout_ns = launch.power.timeout_ms * 1_000_000;
    let end = (duration > 0.0).then(|| Instant::now() + Duration::from_secs_f64(duration));

    let send_power = |on: bool, power: &mut touchplan_ipc::Publisher<PowerCommand>| {
        let _ = power.send(PowerCommand {
            energize: u32::from(on),
            timeout_ns,
            ..Default::default()
        });
    };

    // Start in order, each must report Ready.
    for spec in &launch.stages {
        tracing::info!(stage = %spec.name, command = %spec.command, "starting");
        let child = spawn(spec, common)?;
        let deadline = monotonic_ns() + (spec.start_timeout_s * 1e9) as u64;
        loop {
            match sup.wait(Some(deadline))? {
                Wake::Terminate(_) => {
                    running.push(Running {
                        spec: spec.clone(),
                        child,
                        restarts: 0,
                    });
                    stop_all(&mut running);
                    return Ok(());
                }
                Wake::Deadline => {
                    running.push(Running {
                        spec: spec.clone(),
                        child,
                        restarts: 0,
                    });
                    stop_all(&mut running);
                    bail!(
                        "stage {} did not report Ready within {} s",
                        spec.name,
                        spec.start_timeout_s
                    );
                }
                Wake::Ready(_) => {
                    refresh.try_tick()?;
                    send_power(false, &mut power);
                }
            }
            beats.for_each(|b| {
                last.insert(b.stage_name().to_string(), *b);
            })?;
            if last.get(&spec.name).is_some_and(|b| {
                matches!(
                    StageState::from_code(b.state),
                    Some(StageState::Ready | StageState::Running | StageState::Degraded)
                )
            }) {
                break;
            }
        }
        tracing::info!(stage = %spec.name, "ready");
        running.push(Running {
            spec: spec.clone(),
            child,
            restarts: 0,
        });
    }
    let mut energize = true;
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
        beats.for_each(|b| {
            last.insert(b.stage_name().to_string(), *b);
        })?;
        for r in running.iter_mut() {
            if let Ok(Some(st)) = r.child.try_wait() {
                tracing::warn!(stage = %r.spec.name, status = %st, "stage exited");
                if r.spec.critical {
                    energize = false;
                    tracing::error!(stage = %r.spec.name, "critical stage failed: power cut");
                }
                if r.restarts >= r.spec.max_restarts {
                    energize = false;
                    tracing::error!(stage = %r.spec.name, "restart limit reached: power cut");
                    continue;
                }
                r.restarts += 1;
                sup.node().try_cleanup_dead_nodes();
                match spawn(&r.spec, common) {
                    Ok(c) => r.child = c,
                    Err(e) => tracing::error!("{e:#}"),
                }
            }
        }
        if last.values().any(|b| b.state == StageState::Fault as u32) && energize {
            energize = false;
            tracing::error!("a stage reports Fault: power cut");
        }
        send_power(energize, &mut power);
        if end.is_some_and(|e| Instant::now() >= e) {
            break;
        }
    }
    send_power(false, &mut power);
    stop_all(&mut running);
    sup.shutdown();
    Ok(())
}

/// SIGTERM in reverse order, SIGKILL after 2 s.
fn stop_all(running: &mut [Running]) {
    for r in running.iter_mut().rev() {
        let pid = r.child.id() as i32;
        // SAFETY: signalling our own child.
        unsafe { libc::kill(pid, libc::SIGTERM) };
        let t0 = Instant::now();
        loop {
            match r.child.try_wait() {
                Ok(Some(st)) => {
                    tracing::info!(stage = %r.spec.name, status = %st, "stopped");
                    break;
                }
                Ok(None) if t0.elapsed() < Duration::from_secs(2) => {
                    std::thread::sleep(Duration::from_millis(2));
                }
                _ => {
                    tracing::warn!(stage = %r.spec.name, "no exit after SIGTERM: SIGKILL");
                    let _ = r.child.kill();
                    let _ = r.child.wait();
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
