//! `touchplan-ethercat`: the 1 kHz cycle master stage (see the library docs).
//!
//! At every tick of the (steerable) cycle timer, the newest `JointCommand` goes through
//! `touchplan_ethercat::stage::EthercatStage` into the drive outputs, the backend exchanges
//! them, and the inputs become `JointState` k, followed by the cycle event; the wiring is
//! `touchplan_ethercat::ports`.

use anyhow::Context;
use clap::Parser;
use touchplan_ethercat::backend::{Backend, ethercrab::EthercrabBackend, sim::SimBackend};
use touchplan_ethercat::config::{BackendKind, EthercatConfig};
use touchplan_ethercat::{cycle::CycleConfig, ports::EthercatPorts, stage::EthercatStage};
use touchplan_runtime::{Stage, cli::CommonArgs, exit::ConfigContext};

#[global_allocator]
static ALLOC: touchplan_runtime::alloc::CyclicAlloc = touchplan_runtime::alloc::CyclicAlloc;

#[derive(Parser)]
#[command(
    version,
    about = "touchplan's 1 kHz cycle master: CiA 402 drives over EtherCAT or the sim bus"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    touchplan_runtime::exit::main_with(run)
}

fn run() -> anyhow::Result<()> {
    let args: Args = touchplan_runtime::exit::parse_args();
    args.common.init_logging("ethercat");
    let ns = args.common.namespace()?;
    let path = (args.common.config.clone()).unwrap_or_else(|| "config/ethercat/sim.toml".into());
    let cfg = EthercatConfig::load(&path).context("loading the ethercat configuration");
    let cfg = cfg.config_error()?;
    let limits = cfg
        .joint_limits()
        .context("matching drives to the robot model");
    let limits = limits.config_error()?;
    if let Err(e) = cfg.rt.apply() {
        tracing::warn!(error = %e, "real-time settings not applied; continuing without them");
    }
    let mut ecat = EthercatStage::new(&CycleConfig::from_config(&cfg, &limits))?;
    let mut stage = Stage::builder("ethercat").namespace(ns.clone()).create()?;
    let backend: Box<dyn Backend> = match cfg.backend {
        BackendKind::Sim => Box::new(SimBackend::new(
            stage.node(),
            &ns,
            cfg.sim.answer_timeout_us,
        )?),
        BackendKind::Ethercrab => {
            Box::new(EthercrabBackend::start(&cfg).context("opening the EtherCAT bus")?)
        }
    };
    let period_ns = cfg.cycle_period_us * 1000;
    let mut ports = EthercatPorts::open(&mut stage, &ns, backend, period_ns)?;
    let (backend, drives) = (ports.backend_name(), ecat.len());
    tracing::info!(%ns, backend, drives, config = %path.display(), "ethercat stage starting");
    while ports.on_wake(stage.wait(None)?, &mut stage, &mut ecat)? {}
    ports.finish(&stage, &ecat);
    stage.shutdown();
    Ok(())
}
