//! `touchplan-view` (`touchplan view`): serves a namespace to Foxglove until SIGINT / SIGTERM
//! or `--duration`, then prints what it sent and dropped.
//!
//! ```text
//! touchplan view --port 8765          # Foxglove: Open connection -> Foxglove WebSocket
//!                                     #           ws://localhost:8765
//! ```

use anyhow::Context;
use clap::Parser;
use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use touchplan_runtime::cli::CommonArgs;
use touchplan_runtime::signals;
use touchplan_view::View;

#[derive(Parser)]
#[command(
    version,
    about = "Serve a touchplan namespace to Foxglove (WebSocket protocol v1)"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// The TCP port (0: any free one, printed).
    #[arg(long, default_value_t = 8765)]
    port: u16,
    /// The address to listen on (0.0.0.0: every interface).
    #[arg(long, default_value = "127.0.0.1")]
    bind: IpAddr,
    /// The robot model for /tf, /joint_states and the 3D panel (default
    /// config/robot/crops9.urdf of the installation).
    #[arg(long, conflicts_with = "no_urdf")]
    urdf: Option<PathBuf>,
    /// No robot model.
    #[arg(long)]
    no_urdf: bool,
    /// At most this many messages per second per publisher and topic.
    #[arg(long, default_value_t = 30.0)]
    rate: f64,
    /// Stop after this many seconds (default: until SIGINT / SIGTERM).
    #[arg(long)]
    duration: Option<f64>,
}

fn main() -> anyhow::Result<()> {
    // First, before any thread exists: every thread inherits the blocked mask.
    signals::block_termination_signals().context("blocking SIGTERM/SIGINT")?;
    let args = Args::parse();
    args.common.init_logging("view");
    let ns = args.common.namespace()?;
    let sigfd = signals::termination_signalfd().context("signalfd")?;
    let mut b = View::builder(ns.clone())
        .bind(SocketAddr::new(args.bind, args.port))
        .rate(args.rate);
    if let Some(u) = &args.urdf {
        b = b.urdf(u);
    }
    if args.no_urdf {
        b = b.no_urdf();
    }
    let view = b
        .start()
        .with_context(|| format!("serving namespace {ns} to Foxglove"))?;
    let addr = view.local_addr();
    let host = if addr.ip().is_unspecified() {
        "localhost".to_string()
    } else {
        addr.ip().to_string()
    };
    // One line on stdout a script (or test) can wait for.
    println!(
        "serving namespace {ns} on ws://{host}:{} ({} channels; Foxglove: Open connection, \
         Foxglove WebSocket)",
        addr.port(),
        view.channels().len()
    );
    let end = args
        .duration
        .filter(|d| d.is_finite() && *d > 0.0)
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
    eprint!("{}", view.stop());
    Ok(())
}
