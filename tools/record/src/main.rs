//! `touchplan-record`: records every service of a namespace to an MCAP file until SIGINT /
//! SIGTERM or `--duration`, then prints the per-channel counts.
//!
//! ```text
//! touchplan-record --namespace touchplan --out run.mcap --duration 10 \
//!     --launch config/launch/sim.toml --urdf config/robot/crops9.urdf
//! ```
//!
//! An empty recording is an error (exit 1, the file is still finalized): when no channel has
//! received a sample within `--wait` seconds (default 10) it stops at once; at the end, when no
//! channel holds a message, or (with `--channels`) when a channel asked for holds none. The
//! message names each empty channel, its service and why (never appeared / no sample).

use anyhow::{Context, bail};
use clap::Parser;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use touchplan_ipc::registry::{self, TopicInfo};
use touchplan_record::{ChannelStats, Recorder, Summary};
use touchplan_runtime::cli::CommonArgs;
use touchplan_runtime::signals;

#[global_allocator]
static ALLOC: touchplan_runtime::alloc::CyclicAlloc = touchplan_runtime::alloc::CyclicAlloc;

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
    /// Give up (exit 1) when no channel has received a sample within this many seconds.
    #[arg(long, default_value_t = 10.0)]
    wait: f64,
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
    if !(args.wait.is_finite() && args.wait > 0.0) {
        bail!("--wait {}: must be a finite time > 0 s", args.wait);
    }
    let give_up = Instant::now() + Duration::from_secs_f64(args.wait);
    let mut gave_up = false;
    loop {
        if let Some(sig) = signals::read_signal(&sigfd) {
            eprintln!("signal {sig}: stopping");
            break;
        }
        if end.is_some_and(|e| Instant::now() >= e) {
            break;
        }
        if Instant::now() >= give_up && registry::TOPICS.iter().all(|t| rec.received(t) == 0) {
            gave_up = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let summary = rec
        .stop()
        .with_context(|| format!("finishing {}", args.out.display()))?;
    println!("{summary}");
    if let Some(why) = empty(&summary, &ns, !args.channels.is_empty()) {
        let when = if gave_up {
            format!("no sample within --wait {} s", args.wait)
        } else {
            format!("after {:.1} s", summary.elapsed.as_secs_f64())
        };
        bail!(
            "{}: nothing recorded from namespace {ns} ({when}): {why} (is the pipeline running? \
             check --namespace / TOUCHPLAN_NAMESPACE, TOUCHPLAN_IOX2_ROOT and \
             TOUCHPLAN_IOX2_PREFIX)",
            args.out.display()
        );
    }
    Ok(())
}

/// What is missing from a recording, if that makes it a failure: every channel when none holds
/// a message, else (`strict`: the channels were asked for by name) the empty ones among them.
fn empty(summary: &Summary, ns: &touchplan_ipc::Namespace, strict: bool) -> Option<String> {
    let missing: Vec<&ChannelStats> = summary.channels.iter().filter(|s| s.written == 0).collect();
    if missing.is_empty() || (!strict && missing.len() < summary.channels.len()) {
        return None;
    }
    let list: Vec<String> = missing
        .iter()
        .map(|s| {
            let why = if !s.opened {
                "service never appeared"
            } else if s.received == 0 {
                "no publisher sent a sample"
            } else {
                "samples received, none written"
            };
            format!("{} ({}: {why})", s.topic.key, ns.join(s.topic.suffix))
        })
        .collect();
    Some(format!("no data on {}", list.join(", ")))
}
