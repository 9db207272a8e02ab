//! `touchplan`: the supervisor and the user's entry point.
//!
//! - `touchplan up [LAUNCH]`: start the stages of the launch file in order (default
//!   `config/launch/sim.toml`), wait for each to be Ready, energize the power relay, keep it
//!   refreshed, restart stages by their policy; Ctrl-C / SIGTERM / `touchplan stop` cuts power
//!   and stops everything in reverse order.
//! - `touchplan status [--watch]`, `touchplan stop`, `touchplan restart STAGE`: asked of the
//!   running supervisor over its control service (`<ns>/supervisor/control`).
//! - `touchplan goal X Y Z [--via X,Y,Z ...] [--speed V] [--wait]`: a task-space goal and the
//!   planner's answer (`touchplan_supervisor::goal`).
//! - `touchplan view ...`: becomes `touchplan-view` (the live Foxglove view); `touchplan up
//!   --view` runs it beside the pipeline.
//! - `touchplan iox2-config [PATH]`: the iceoryx2 configuration file for `iox2` and other
//!   clients (`touchplan_supervisor::iox2_config`).
//! - `touchplan experiment ...`: runs `touchplan-experiment` (the paper's experiments).
//! - `touchplan replay REC.mcap --stage STAGE [--command EXE]`: runs `touchplan-replay` (a
//!   recording's inputs of one stage fed to it or its replacement in lockstep, outputs compared).

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use touchplan_runtime::cli::CommonArgs;
use touchplan_supervisor::{client, goal};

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
        /// Once the planner runs, send the demo goal (a small loop near the start pose) and
        /// repeat it until stopped.
        #[arg(long)]
        demo: bool,
        /// The demo goal file (default: demo-goal.toml beside the launch file, else
        /// config/launch/demo-goal.toml of the installation).
        #[arg(long, requires = "demo")]
        demo_goal: Option<PathBuf>,
        /// Also serve the live view (`touchplan view`) while the pipeline runs.
        #[arg(long)]
        view: bool,
        /// The live view's port (with --view; 0: any free one, printed).
        #[arg(long, default_value_t = 8765, requires = "view")]
        view_port: u16,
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
    /// Send a task-space goal to the planner and print its answer (exit 0 accepted, 1 refused,
    /// 2 no answer); with --wait, the progress until it is done.
    #[command(allow_negative_numbers = true)]
    Goal {
        /// The end point X Y Z (m, world frame).
        #[arg(num_args = 3, value_names = ["X", "Y", "Z"], required = true)]
        point: Vec<f64>,
        /// A way-point X,Y,Z before the end point (repeatable, in order).
        #[arg(long, value_parser = goal::parse_point, allow_hyphen_values = true)]
        via: Vec<[f64; 3]>,
        /// Tip speed along the path (m/s; 0: the planner's default).
        #[arg(long, default_value_t = 0.0)]
        speed: f64,
        /// Print the progress and return when the goal is done.
        #[arg(long)]
        wait: bool,
        /// Seconds to wait for the acknowledgement.
        #[arg(long, default_value_t = goal::ACK_TIMEOUT.as_secs_f64())]
        timeout: f64,
    },
    /// The live view: serve the pipeline to Foxglove (`touchplan-view`, e.g. `--port 8765`).
    #[command(disable_help_flag = true)]
    View {
        /// Arguments of `touchplan-view`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Write the iceoryx2 configuration file with touchplan's root and prefix, for `iox2` and
    /// other iceoryx2 clients (iox2 reads only ./config/iceoryx2.toml,
    /// ~/.config/iceoryx2/iceoryx2.toml or /etc/iceoryx2/iceoryx2.toml).
    #[command(name = "iox2-config")]
    Iox2Config {
        /// Where to write it.
        #[arg(default_value = touchplan_supervisor::iox2_config::DEFAULT_PATH)]
        path: PathBuf,
        /// Replace an existing file.
        #[arg(long)]
        force: bool,
    },
    /// Run one of the paper's experiments (`touchplan-experiment`, e.g. `elastic-band --out DIR`).
    #[command(disable_help_flag = true)]
    Experiment {
        /// Arguments of `touchplan-experiment`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Feed a recording's inputs of one stage to it, or to the executable that replaces it, in
    /// lockstep, and compare its outputs (`touchplan-replay`, e.g. `REC.mcap --stage planner`).
    #[command(disable_help_flag = true)]
    Replay {
        /// Arguments of `touchplan-replay`.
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
    touchplan_runtime::exit::main_with(run)
}

fn run() -> anyhow::Result<()> {
    let args: Args = touchplan_runtime::exit::parse_args();
    args.common.init_logging("touchplan");
    let out = &mut std::io::stdout();
    let result = match &args.command {
        Cmd::Up {
            launch,
            duration,
            demo,
            demo_goal,
            view,
            view_port,
        } => {
            let launch = launch.clone().unwrap_or_else(|| {
                touchplan_runtime::cli::default_config("config/launch/sim.toml")
            });
            let viewer = if *view {
                Some(start_view(&args.common, *view_port)?)
            } else {
                None
            };
            let result = if *demo {
                up_with_demo(&args.common, &launch, *duration, demo_goal.as_deref())
            } else {
                touchplan_supervisor::up::up(&args.common, &launch, *duration)
            };
            if let Some(child) = viewer {
                stop_view(child);
            }
            result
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
        Cmd::Goal {
            point,
            via,
            speed,
            wait,
            timeout,
        } => {
            let mut points = via.clone();
            points.push([point[0], point[1], point[2]]);
            let timeout = std::time::Duration::from_secs_f64(timeout.clamp(0.0, 3600.0));
            match goal::run(&args.common, &points, *speed, *wait, timeout, out) {
                Ok(()) => Ok(()),
                // The refusal was printed as the answer; the code says it.
                Err(e @ goal::GoalError::Refused { .. }) => {
                    std::process::exit(e.exit_code().into())
                }
                Err(e) => {
                    let code = e.exit_code();
                    if code != 0 {
                        let e = anyhow::Error::from(e);
                        if !touchplan_runtime::cli::log_final_error(args.common.log_format, &e) {
                            eprintln!("Error: {e:#}");
                        }
                    }
                    std::process::exit(code.into());
                }
            }
        }
        Cmd::View { args: rest } => {
            run_tool(&args.common, "touchplan-view", "touchplan view", rest)
        }
        Cmd::Iox2Config { path, force } => {
            let settings = touchplan_ipc::IoxSettings::from_env();
            let written = touchplan_supervisor::iox2_config::write(&settings, Some(path), *force)?;
            println!(
                "wrote {} (root-path {}, prefix {}); iox2 reads it when started from {}",
                written.display(),
                settings.root.display(),
                settings.prefix,
                if written == std::path::Path::new(touchplan_supervisor::iox2_config::DEFAULT_PATH)
                {
                    "this directory".to_string()
                } else {
                    "a directory whose config/iceoryx2.toml it is, or as \
                     ~/.config/iceoryx2/iceoryx2.toml or /etc/iceoryx2/iceoryx2.toml"
                        .to_string()
                }
            );
            Ok(())
        }
        Cmd::Experiment { args: rest } => run_tool(
            &args.common,
            "touchplan-experiment",
            "touchplan experiment",
            rest,
        ),
        Cmd::Replay { args: rest } => {
            run_tool(&args.common, "touchplan-replay", "touchplan replay", rest)
        }
    };
    match result {
        // The reader of our output went away (`touchplan status | head -1`): nothing failed.
        Err(e) if client::is_broken_pipe(&e) => Ok(()),
        // In JSON format the last line is JSON too.
        Err(e) if touchplan_runtime::cli::log_final_error(args.common.log_format, &e) => {
            std::process::exit(1)
        }
        r => r,
    }
}

/// Becomes a touchplan tool found beside `touchplan` with `rest` (exec: same pid, so a signal
/// to `touchplan view` reaches the tool and nothing is left behind); argv[0] names the command
/// in its usage lines (`touchplan experiment`). The common options given before the command
/// (`touchplan --namespace x view`) reach it as their environment variables; the same options
/// after it win. Returns only when the exec failed.
fn run_tool(common: &CommonArgs, tool: &str, argv0: &str, rest: &[String]) -> anyhow::Result<()> {
    let exe = touchplan_supervisor::spawn::resolve(tool);
    let format = log_format_name(common);
    let err = std::process::Command::new(&exe)
        .arg0(argv0)
        .args(rest)
        .env("TOUCHPLAN_NAMESPACE", &common.namespace)
        .env("TOUCHPLAN_LOG_FORMAT", format)
        .env("TOUCHPLAN_LOG", &common.log_level)
        .exec();
    Err(err).with_context(|| format!("running {}", exe.display()))
}

/// The value of `--log-format` / `TOUCHPLAN_LOG_FORMAT` for `common`.
fn log_format_name(common: &CommonArgs) -> &'static str {
    match common.log_format {
        touchplan_runtime::cli::LogFormat::Human => "human",
        touchplan_runtime::cli::LogFormat::Json => "json",
    }
}

/// `touchplan up --view`: `touchplan-view` as a child in its own process group (a Ctrl-C on
/// the terminal reaches only the supervisor) that gets SIGTERM if `touchplan` dies.
fn start_view(common: &CommonArgs, port: u16) -> anyhow::Result<std::process::Child> {
    let exe = touchplan_supervisor::spawn::resolve("touchplan-view");
    let format = log_format_name(common);
    let mut cmd = std::process::Command::new(&exe);
    cmd.arg0("touchplan view")
        .args(["--port", &port.to_string(), "--log-format", format])
        .args([
            "--namespace",
            &common.namespace,
            "--log-level",
            &common.log_level,
        ])
        .stdin(std::process::Stdio::null());
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            libc::setpgid(0, 0);
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            Ok(())
        });
    }
    cmd.spawn()
        .with_context(|| format!("starting the live view {}", exe.display()))
}

/// Ends the live view of `touchplan up --view` (SIGTERM, then SIGKILL after 3 s).
fn stop_view(mut child: std::process::Child) {
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let t0 = std::time::Instant::now();
    while t0.elapsed() < std::time::Duration::from_secs(3) {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// `touchplan up --demo`: the pipeline, and the demo goal from a thread of its own
/// ([`goal::demo`]); the thread ends before the supervisor returns.
fn up_with_demo(
    common: &CommonArgs,
    launch: &std::path::Path,
    duration: f64,
    demo_goal: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let file = demo_goal.map_or_else(
        || goal::default_demo_file(launch),
        std::path::Path::to_path_buf,
    );
    let demo = {
        use touchplan_runtime::exit::ConfigContext;
        goal::DemoGoal::load(&file).config_error()?
    };
    let ns = common.namespace()?;
    // Before the thread exists: it must never take a termination signal (the supervisor's).
    touchplan_runtime::signals::block_termination_signals().context("blocking SIGTERM/SIGINT")?;
    let stop = Arc::new(AtomicBool::new(false));
    let thread = {
        let stop = stop.clone();
        let settings = touchplan_ipc::IoxSettings::from_env();
        std::thread::Builder::new()
            .name("demo-goal".into())
            .spawn(move || goal::demo(ns, settings, demo, stop))
            .context("starting the demo goal thread")?
    };
    let result = touchplan_supervisor::up::up(common, launch, duration);
    stop.store(true, Ordering::Release);
    let _ = thread.join();
    result
}
