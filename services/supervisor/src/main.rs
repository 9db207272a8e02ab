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
use std::path::PathBuf;
use std::time::{Duration, Instant};
use touchplan_ipc::control::ControlClient;
use touchplan_ipc::{ControlRequest, ControlResponse, StageState, cli::CommonArgs};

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
    /// Run one of the paper's experiments (`touchplan-experiment`, e.g. `elastic-band --out DIR`).
    #[command(disable_help_flag = true)]
    Experiment {
        /// Arguments of `touchplan-experiment`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
}

fn main() -> std::process::ExitCode {
    touchplan_ipc::exit::main_with(run)
}

fn run() -> anyhow::Result<()> {
    let args: Args = touchplan_ipc::exit::parse_args();
    args.common.init_logging("touchplan");
    match &args.command {
        Cmd::Up { launch, duration } => {
            touchplan_supervisor::up::up(&args.common, launch, *duration)
        }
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
