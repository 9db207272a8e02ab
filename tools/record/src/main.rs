//! `touchplan-record`: records every service of a namespace to an MCAP file until SIGINT /
//! SIGTERM or `--duration`, then prints the per-channel counts.
//!
//! ```text
//! touchplan-record --namespace touchplan --out run.mcap --duration 10 \
//!     --launch config/launch/sim.toml --urdf config/robot/crops9.urdf
//! ```

use anyhow::Context;
use clap::Parser;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use touchplan_ipc::cli::CommonArgs;
use touchplan_ipc::registry::{self, TopicInfo};
use touchplan_ipc::signals;
use touchplan_record::Recorder;

#[global_allocator]
static ALLOC: touchplan_ipc::alloc::CyclicAlloc = touchplan_ipc::alloc::CyclicAlloc;

#[derive(Parser)]
#[command(
    version,
    about = "Record every service of a touchplan namespace to an MCAP file"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// The MCAP file to write.
    #[arg(long)]
    out: PathBuf,
    /// Stop after this many seconds (default: until SIGINT / SIGTERM).
    #[arg(long)]
    duration: Option<f64>,
    /// Record only these topics (comma separated keys or names: joint_state,tactile,...;
    /// default every topic of the registry).
    #[arg(long, value_delimiter = ',', value_parser = parse_topic)]
    channels: Vec<&'static TopicInfo>,
    /// The robot model: attached, joint names and frame transforms from it (default
    /// config/robot/crops9.urdf if it exists).
    #[arg(long, conflicts_with = "no_urdf")]
    urdf: Option<PathBuf>,
    /// No robot model.
    #[arg(long)]
    no_urdf: bool,
    /// The launch file of the run: attached, with every configuration it names.
    #[arg(long)]
    launch: Option<PathBuf>,
    /// More files to attach (repeatable).
    #[arg(long)]
    attach: Vec<PathBuf>,
    /// Frame transforms for every this many joint states.
    #[arg(long, default_value_t = 10)]
    tf_every: u64,
}

fn parse_topic(s: &str) -> Result<&'static TopicInfo, String> {
    registry::find(s).ok_or_else(|| {
        let keys: Vec<&str> = registry::TOPICS.iter().map(|t| t.key).collect();
        format!("unknown topic {s:?}; known: {}", keys.join(", "))
    })
}

fn main() -> anyhow::Result<()> {
    // First, before any thread exists: every thread inherits the blocked mask.
    signals::block_termination_signals().context("blocking SIGTERM/SIGINT")?;
    let args = Args::parse();
    args.common.init_logging("record");
    let ns = args.common.namespace()?;
    let sigfd = signals::termination_signalfd().context("signalfd")?;
    let mut builder = Recorder::builder(ns.clone())
        .output(&args.out)
        .transforms_every(args.tf_every);
    if let Some(u) = &args.urdf {
        builder = builder.urdf(u);
    }
    if args.no_urdf {
        builder = builder.no_urdf();
    }
    if let Some(l) = &args.launch {
        builder = builder.launch(l);
    }
    for a in &args.attach {
        builder = builder.attach(a);
    }
    if !args.channels.is_empty() {
        builder = builder.topics(&args.channels);
    }
    let rec = builder
        .start()
        .with_context(|| format!("recording {ns} to {}", args.out.display()))?;
    eprintln!("recording namespace {ns} to {}", args.out.display());
    let end = args
        .duration
        .filter(|d| *d > 0.0)
        .map(|d| Instant::now() + Duration::from_secs_f64(d));
    loop {
        if let Some(sig) = signals::read_signal(&sigfd) {
            eprintln!("signal {sig}: stopping");
            break;
        }
        if end.is_some_and(|e| Instant::now() >= e) {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let summary = rec
        .stop()
        .with_context(|| format!("finishing {}", args.out.display()))?;
    println!("{summary}");
    Ok(())
}
