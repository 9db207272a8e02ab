//! `touchplan-filter`: the filter stage. Woken by the cycle event of the ethercat stage, it
//! takes the newest tactile sample of every contact module (zero-order hold), runs it through
//! the module's `ContactFilter` (low-pass, direction filter, threshold eq. (35)) and publishes
//! the `ContactForce` of cycle k, then notifies the planner. Stale or missing tactile data
//! gives a contact flagged STALE with zero forces (never an old force as a new one). The logic
//! is `touchplan_filter::stage::ContactStage`, the wiring `touchplan_filter::ports`.
#![forbid(unsafe_code)]

use anyhow::Context;
use clap::Parser;
use touchplan_filter::{ContactFilterConfig, ports::FilterPorts, stage::ContactStage};
use touchplan_runtime::exit::ConfigContext;
use touchplan_runtime::{Stage, cli::CommonArgs, cli::default_config};

#[global_allocator]
static ALLOC: touchplan_runtime::alloc::CyclicAlloc = touchplan_runtime::alloc::CyclicAlloc;

#[derive(Parser)]
#[command(
    version,
    about = "Filter stage: tactile samples -> contact forces of cycle k"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Number of contact modules (ids 0..n) published in every ContactForce.
    #[arg(long, default_value_t = 1)]
    modules: u32,
    /// A tactile sample older than this is stale (ms).
    #[arg(long, default_value_t = 12.0)]
    stale_ms: f64,
}

fn main() -> std::process::ExitCode {
    touchplan_runtime::exit::main_with(run)
}

fn run() -> anyhow::Result<()> {
    let args: Args = touchplan_runtime::exit::parse_args();
    args.common.init_logging("filter");
    let ns = args.common.namespace()?;
    let path = (args.common.config.clone())
        .unwrap_or_else(|| default_config("config/filter/default.toml"));
    let config = ContactFilterConfig::from_toml_file(&path)
        .with_context(|| format!("loading the filter configuration {}", path.display()))
        .config_error()?;
    let stale_ns = (args.stale_ms * 1e6) as u64;
    let mut filter = ContactStage::new(&config, args.modules as usize, stale_ns)
        .with_context(|| path.display().to_string())
        .config_error()?;
    let mut stage = Stage::builder("filter").namespace(ns.clone()).create()?;
    let mut ports = FilterPorts::open(&stage, &ns)?;
    // A warm standby waits here until the supervisor promotes it (its twin died).
    if stage.standby()? {
        ports.open_outputs(&mut stage, &ns)?;
        stage.ready()?;
        tracing::info!(config = %path.display(), modules = args.modules, "filter stage ready");
        while ports.on_wake(stage.wait(None)?, &mut stage, &mut filter)? {}
    }
    stage.shutdown();
    Ok(())
}
