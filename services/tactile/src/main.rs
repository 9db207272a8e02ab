//! `touchplan-tactile`: the tactile stage. Reads the module's CAN frames (sim bus, socketcan or
//! a candump log), decodes and checks them, computes the wrench on the cover (eqs. (1)-(5))
//! with gravity compensation from link 4's orientation (joint state + robot model), and
//! publishes a `TactileSample` per reading; a STALE sample when no complete reading arrived
//! within the module's `max_age`. The logic is `touchplan_tactile::stage::TactileStage`, the
//! wiring `touchplan_tactile::ports`.
#![forbid(unsafe_code)]

use anyhow::Context;
use clap::Parser;
use std::path::PathBuf;
use touchplan_runtime::exit::ConfigContext;
use touchplan_runtime::{Stage, cli::CommonArgs, cli::default_config};
use touchplan_tactile::ports::{SourceArgs, TactilePorts};
use touchplan_tactile::{setup::Setup, stage::TactileStage};

#[global_allocator]
static ALLOC: touchplan_runtime::alloc::CyclicAlloc = touchplan_runtime::alloc::CyclicAlloc;

/// Tactile stage: CAN frames -> wrench on the cover (eqs. 1-5)
#[derive(Parser)]
#[command(version)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    #[command(flatten)]
    frames: SourceArgs,
    /// Robot model (for link 4's orientation in gravity compensation).
    #[arg(long, default_value_os_t = default_config("config/robot/crops9.urdf"))]
    urdf: PathBuf,
    /// Module id published in the samples (index of the contact module).
    #[arg(long, default_value_t = 0)]
    module_id: u32,
    /// A joint state older than this is not used for gravity compensation (ms).
    #[arg(long, default_value_t = 20.0)]
    joint_state_max_age_ms: f64,
}

fn main() -> std::process::ExitCode {
    touchplan_runtime::exit::main_with(run)
}

fn run() -> anyhow::Result<()> {
    let args: Args = touchplan_runtime::exit::parse_args();
    args.common.init_logging("tactile");
    let ns = args.common.namespace()?;
    let config =
        (args.common.config.clone()).unwrap_or_else(|| default_config("config/tactile/link4.toml"));
    let setup = Setup::load(&config, &args.urdf).config_error()?;
    let source = (args.frames.source()).context("--source replay needs --replay FILE")?;
    let mut stage = Stage::builder("tactile").namespace(ns.clone()).create()?;
    let mut ports = TactilePorts::open(&stage, &ns, &source)?;
    // A warm standby waits here until the supervisor promotes it (its twin died).
    if stage.standby()? {
        ports.open_outputs(&mut stage, &ns)?;
        let js_max_age_ns = (args.joint_state_max_age_ms * 1e6) as u64;
        let (module, id, start) = (&setup.module, args.module_id, touchplan_ipc::time::now_ns());
        let mut tactile =
            TactileStage::new(module, id, setup.chain, setup.link, js_max_age_ns, start);
        stage.ready()?;
        tracing::info!(source = ?args.frames.kind, config = %config.display(), "tactile stage ready");
        while ports.on_wake(
            stage.wait(ports.deadline(&tactile))?,
            &mut stage,
            &mut tactile,
        )? {}
        ports.finish(&tactile);
    }
    stage.shutdown();
    Ok(())
}
