//! `touchplan-replay` (`touchplan replay`): feeds a recording's inputs of one stage to that
//! stage or to the executable that replaces it, in lockstep, records its outputs and prints a
//! per-field comparison with the recorded ones (`touchplan_replay`).
//!
//! ```text
//! touchplan replay DIR/feedback.mcap --stage planner
//! touchplan replay DIR/feedback.mcap --stage planner --command touchplan-example-joint-planner -- --joint 2
//! ```
//!
//! Exit status 0 when the replay ran (whether or not the outputs differ; `--expect-identical`:
//! 1 when they differ), 1 on an error (a recording without the stage's inputs, a stage that
//! gave no output for a cycle).

use anyhow::Context;
use clap::Parser;
use std::path::PathBuf;
use touchplan_replay::{Options, StageKind, replay};
use touchplan_runtime::cli::CommonArgs;

#[derive(Parser)]
#[command(
    version,
    about = "Feed a recording's inputs of one stage to it (or its replacement) in lockstep and compare its outputs"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// The recording (e.g. DIR/feedback.mcap of `touchplan experiment elastic-band --clock lockstep`).
    recording: PathBuf,
    /// The stage to feed.
    #[arg(long, value_enum)]
    stage: StageKind,
    /// The executable that replaces the stage (default: the shipped stage's library step, in
    /// this process); started in a sandbox of its own, its arguments after `--`.
    #[arg(long)]
    command: Option<PathBuf>,
    /// The replay's recording (default: <rec>.replay-<stage>.mcap beside the recording).
    #[arg(long)]
    out: Option<PathBuf>,
    /// The planner configuration (default: the one the recording names, else the planner's default).
    #[arg(long)]
    planner_config: Option<PathBuf>,
    /// The robot model (default: the recording's, else config/robot/crops9.urdf).
    #[arg(long)]
    urdf: Option<PathBuf>,
    /// Exit 1 when an output differs from the recorded one (for CI).
    #[arg(long)]
    expect_identical: bool,
    /// How long to wait for the stage's output of a cycle (s).
    #[arg(long, default_value_t = 2.0)]
    output_timeout: f64,
    /// Arguments of the replacing executable.
    #[arg(last = true)]
    args: Vec<String>,
}

fn main() -> std::process::ExitCode {
    touchplan_runtime::exit::main_with(run)
}

fn run() -> anyhow::Result<()> {
    let args = Args::parse();
    args.common.init_logging("replay");
    anyhow::ensure!(
        args.output_timeout.is_finite() && args.output_timeout > 0.0,
        "--output-timeout must be > 0 s"
    );
    let mut opts = Options::new(&args.recording, args.stage);
    opts.command = args.command.clone();
    opts.args = args.args.clone();
    opts.out = args.out.clone();
    opts.planner_config = args.planner_config.clone();
    opts.urdf = args.urdf.clone();
    opts.waits.output = std::time::Duration::from_secs_f64(args.output_timeout.min(3600.0));
    if opts.command.is_none() && !opts.args.is_empty() {
        anyhow::bail!("arguments after -- are the replacing executable's: give --command");
    }
    let outcome = replay(&opts).with_context(|| {
        format!(
            "replaying {} into the {} stage",
            args.recording.display(),
            args.stage.name()
        )
    })?;
    println!(
        "replayed {} cycles of {} into {} in {:.2} s; outputs in {}",
        outcome.cycles,
        args.recording.display(),
        outcome.replaced_by,
        outcome.wall.as_secs_f64(),
        outcome.out.display()
    );
    for n in &outcome.notes {
        println!("note: {n}");
    }
    print!("{}", outcome.comparison);
    if args.expect_identical && !outcome.comparison.identical() {
        std::process::exit(1);
    }
    Ok(())
}
