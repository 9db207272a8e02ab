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
use touchplan_runtime::lockstep::LockstepConfig;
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
    let lockstep = touchplan_ipc::time::is_lockstep();
    let lockstep_cfg = LockstepConfig::from_env().config_error()?;
    if lockstep && cfg.backend != BackendKind::Sim {
        anyhow::bail!(
            "the lockstep clock runs the sim backend only (a real bus runs in real time)"
        );
    }
    // In lockstep the sim's answer may take as long as a phase (the run waits; nothing is late).
    let answer_timeout_us = match lockstep {
        true => lockstep_cfg.wait_ns / 1000,
        false => cfg.sim.answer_timeout_us,
    };
    let backend: Box<dyn Backend> = match cfg.backend {
        BackendKind::Sim => Box::new(SimBackend::new(stage.node(), &ns, answer_timeout_us)?),
        BackendKind::Ethercrab => {
            Box::new(EthercrabBackend::start(&cfg).context("opening the EtherCAT bus")?)
        }
    };
    let period_ns = cfg.cycle_period_us * 1000;
    let mut ports = EthercatPorts::open(&mut stage, &ns, backend, period_ns)?;
    if lockstep {
        ports.use_lockstep(&mut stage, &ns, lockstep_cfg)?;
    }
    let (backend, drives, clock) = (
        ports.backend_name(),
        ecat.len(),
        touchplan_ipc::time::mode(),
    );
    let config = path.display();
    tracing::info!(%ns, backend, drives, clock = clock.as_str(), %config, "ethercat stage starting");
    while ports.on_wake(stage.wait(ports.deadline())?, &mut stage, &mut ecat)? {}
    ports.finish(&stage, &ecat);
    stage.shutdown();
    Ok(())
}
