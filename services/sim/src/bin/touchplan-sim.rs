//! `touchplan-sim`: the hardware stand-in stage. Answers every `ProcessDataOut` of the ethercat
//! stage with one `ProcessDataIn` (one 1 ms physics step), sends the tactile module's CAN
//! frames on the sim bus, obeys the power relay's dead-man refresh and `SimControl`, and
//! publishes its drive guard (`sim/drive_guard`: what a drive would refuse, counted). The logic
//! is `touchplan_sim::stage::SimStage`, the wiring `touchplan_sim::ports`.
//!
//! `--power always-on` energizes the relay permanently: run the sim and the ethercat stage
//! without a supervisor (that is what the earlier stages' tests do).

use anyhow::Context;
use clap::Parser;
use touchplan_runtime::exit::ConfigContext;
use touchplan_runtime::{Stage, cli::CommonArgs};
use touchplan_sim::{PowerMode, Sim, SimConfig, ports::SimPorts, stage::SimStage};

#[global_allocator]
static ALLOC: touchplan_runtime::alloc::CyclicAlloc = touchplan_runtime::alloc::CyclicAlloc;

#[derive(Parser)]
#[command(
    version,
    about = "Simulated drives, elastic band, tactile module, CAN bus and power relay"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Seed of the sensor noise and CAN faults (default: the config's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Power relay: obey power/command (`relay`) or energized permanently (`always-on`).
    #[arg(long, value_enum)]
    power: Option<PowerMode>,
}

fn main() -> std::process::ExitCode {
    touchplan_runtime::exit::main_with(run)
}

fn run() -> anyhow::Result<()> {
    let args: Args = touchplan_runtime::exit::parse_args();
    args.common.init_logging("sim");
    let ns = args.common.namespace()?;
    let path = (args.common.config.clone()).unwrap_or_else(|| "config/sim/default.toml".into());
    let mut config = SimConfig::load(&path)
        .with_context(|| format!("loading {}", path.display()))
        .config_error()?;
    if let Some(p) = args.power {
        config.file.power.mode = p;
    }
    let seed = args.seed.unwrap_or(config.file.seed);
    let sim = Sim::new(&config, seed)
        .context("building the simulator")
        .config_error()?;
    let mut sim = SimStage::new(sim, (config.file.power.publish_period_ms * 1e6) as u64);
    let mut stage = Stage::builder("sim")
        .namespace(ns.clone())
        .create()
        .context("creating the sim stage")?;
    let mut ports = SimPorts::open(&mut stage, &ns)?;
    ports.send_relay(sim.relay_state())?;
    stage.ready()?;
    let drives = sim.sim().drive_count();
    tracing::info!(%ns, seed, power = ?config.file.power.mode, drives, "sim ready");
    while ports.on_wake(stage.wait(None)?, &mut stage, &mut sim)? {}
    SimPorts::finish(&sim);
    stage.shutdown();
    Ok(())
}
