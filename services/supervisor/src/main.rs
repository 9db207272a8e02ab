//! `touchplan`: the supervisor and the user's entry point.
//!
//! - `touchplan up [LAUNCH]`: start the stages of the launch file in order (default
//!   `config/launch/sim.toml`), wait for each to be Ready, energize the power relay, keep it
//!   refreshed, restart stages by their policy; Ctrl-C / SIGTERM / `touchplan stop` cuts power
//!   and stops everything in reverse order.
//! - `touchplan status [--watch]`, `touchplan stop`, `touchplan restart STAGE`: asked of the
//!   running supervisor over its control service (`<ns>/supervisor/control`).
//! - `touchplan experiment ...`: runs `touchplan-experiment` (the paper's experiments).

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use touchplan_ipc::cli::CommonArgs;
use touchplan_supervisor::client;

mod topic;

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
        /// Launch file (default: config/launch/sim.toml of the installation).
        launch: Option<PathBuf>,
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
    /// Power after a latched cut: `touchplan power on` (refused while a stage is down or in
    /// Fault; after an EtherCAT bus loss the drives stay disabled until this).
    Power {
        #[command(subcommand)]
        cmd: PowerCmd,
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

#[derive(clap::Subcommand)]
enum PowerCmd {
    /// Clear the latched cut and energize the relay; waits until it is energized.
    On {
        /// Seconds to wait for the relay.
        #[arg(long, default_value_t = 5.0)]
        timeout: f64,
    },
}

fn main() -> std::process::ExitCode {
    // umask 077 and exit codes (78: a configuration error).
    touchplan_ipc::exit::main_with(run)
}

fn run() -> anyhow::Result<()> {
    let args: Args = touchplan_ipc::exit::parse_args();
    args.common.init_logging("touchplan");
    let out = &mut std::io::stdout();
    let result = match &args.command {
        Cmd::Up { launch, duration } => {
            let launch = launch
                .clone()
                .unwrap_or_else(|| touchplan_ipc::cli::default_config("config/launch/sim.toml"));
            touchplan_supervisor::up::up(&args.common, &launch, *duration)
        }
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
        Cmd::Power {
            cmd: PowerCmd::On { timeout },
        } => client::power_on(&args.common, *timeout, out).map_err(Into::into),
        Cmd::Topic { cmd } => topic::run(&args.common, cmd),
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
