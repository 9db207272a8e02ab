//! `touchplan-bridge`: the Zenoh bridge stage (see the crate documentation and
//! `docs/bridge.md`). Non-critical: the pipeline runs the same with or without it. The process
//! is `touchplan_bridge::run`.

use clap::Parser;
use touchplan_runtime::cli::{CommonArgs, default_config};

#[derive(Parser)]
#[command(
    version,
    about = "Zenoh bridge stage: selected topics out (JSON, ROS 2 CDR), task goals in"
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
    args.common.init_logging("bridge");
    let ns = args.common.namespace()?;
    let path = (args.common.config.clone())
        .unwrap_or_else(|| default_config("config/bridge/default.toml"));
    touchplan_bridge::run::run(&path, &ns)
}
