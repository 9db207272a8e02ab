//! `touchplan-record`: records every service of a namespace to an MCAP file until SIGINT /
//! SIGTERM or `--duration`, then prints the per-channel counts.
//!
//! ```text
//! touchplan-record --namespace touchplan --out run.mcap --duration 10
//! ```

use anyhow::Context;
use clap::Parser;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use touchplan_ipc::cli::CommonArgs;
use touchplan_ipc::signals;
use touchplan_record::{Channel, Recorder};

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
    /// Record only these channels (comma separated: joint_state,tactile,...; default all).
    #[arg(long, value_delimiter = ',')]
    channels: Vec<Channel>,
}

fn main() -> anyhow::Result<()> {
    // First, before any thread exists: every thread inherits the blocked mask.
    signals::block_termination_signals().context("blocking SIGTERM/SIGINT")?;
    let args = Args::parse();
    args.common.init_logging("record");
    let ns = args.common.namespace()?;
    let sigfd = signals::termination_signalfd().context("signalfd")?;
    let mut builder = Recorder::builder(ns.clone()).output(&args.out);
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
