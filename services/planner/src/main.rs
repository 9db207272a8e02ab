//! `touchplan-planner`: the planner stage. Woken by the joint state of cycle k (with the newest
//! contact force, computed in parallel by the filter), it runs one planner step (RMRC eq. (8) with the configured tactile
//! controller) and publishes the joint command of cycle k and a planner status. The step is
//! `touchplan_planner::stage::PlannerStage`, the wiring `touchplan_planner::ports`.
#![forbid(unsafe_code)]

use anyhow::Context;
use clap::Parser;
use std::path::PathBuf;
use touchplan_kinematics::Chain;
use touchplan_planner::{Planner, PlannerConfig, goal::GoalLimits, ports, stage::PlannerStage};
use touchplan_runtime::exit::ConfigContext;
use touchplan_runtime::{Stage, cli::CommonArgs, cli::default_config};

#[global_allocator]
static ALLOC: touchplan_runtime::alloc::CyclicAlloc = touchplan_runtime::alloc::CyclicAlloc;

#[derive(Parser)]
#[command(
    version,
    about = "Planner stage: RMRC with tactile feedback, one step per cycle"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Robot model.
    #[arg(long, default_value_os_t = default_config("config/robot/crops9.urdf"))]
    urdf: PathBuf,
    /// Base link of the chain.
    #[arg(long, default_value = "base_link")]
    base: String,
    /// Tip link of the chain (the end effector).
    #[arg(long, default_value = "tool0")]
    tip: String,
}

fn main() -> std::process::ExitCode {
    touchplan_runtime::exit::main_with(run)
}

fn run() -> anyhow::Result<()> {
    let args: Args = touchplan_runtime::exit::parse_args();
    args.common.init_logging("planner");
    let ns = args.common.namespace()?;
    let path = (args.common.config.clone())
        .unwrap_or_else(|| default_config("config/planner/default.toml"));
    let config = PlannerConfig::load(&path).config_error()?;
    let chain = Chain::from_urdf_file(&args.urdf, &args.base, &args.tip)
        .with_context(|| format!("loading {}", args.urdf.display()))
        .config_error()?;
    let limits = GoalLimits::of(&chain, &config);
    let planner = Planner::new(chain, &config).with_context(|| format!("{}", path.display()));
    let mut planner = PlannerStage::new(planner.config_error()?, limits, &config);
    let mut stage = Stage::builder("planner").namespace(ns.clone()).create()?;
    let mut ports = ports::PlannerPorts::open(stage.node(), &ns)?;
    // A warm standby waits here until the supervisor promotes it (its twin died).
    if stage.standby()? {
        ports.open_outputs(&mut stage, &ns)?;
        stage.ready()?;
        let (controller, dof) = (planner.planner().mode(), planner.planner().chain().dof());
        tracing::info!(config = %path.display(), ?controller, dof, "planner stage ready");
        while ports.on_wake(stage.wait(None)?, &mut stage, &mut planner)? {}
    }
    stage.shutdown();
    Ok(())
}
