//! `touchplan-ethercat`: the 1 kHz cycle master stage (see the library docs).

use anyhow::Context;
use clap::Parser;
use std::time::Duration;
use touchplan_ethercat::backend::ethercrab::EthercrabBackend;
use touchplan_ethercat::backend::sim::SimBackend;
use touchplan_ethercat::backend::{Backend, ExchangeStatus};
use touchplan_ethercat::config::{BackendKind, EthercatConfig};
use touchplan_ethercat::cycle::{Cycle, CycleConfig};
use touchplan_ipc::cli::CommonArgs;
use touchplan_ipc::exit::ConfigContext;
use touchplan_ipc::{
    DriveInputs, DriveOutputs, MAX_JOINTS, PeriodicTimer, Stage, StageState, Wake, topics,
};

#[global_allocator]
static ALLOC: touchplan_ipc::alloc::CyclicAlloc = touchplan_ipc::alloc::CyclicAlloc;

#[derive(Parser)]
#[command(
    version,
    about = "touchplan's 1 kHz cycle master: CiA 402 drives over EtherCAT or the sim bus"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

const DEFAULT_CONFIG: &str = "config/ethercat/sim.toml";

fn main() -> std::process::ExitCode {
    touchplan_ipc::exit::main_with(run)
}

fn run() -> anyhow::Result<()> {
    let args: Args = touchplan_ipc::exit::parse_args();
    args.common.init_logging("ethercat");
    let ns = args.common.namespace()?;
    let path = args
        .common
        .config
        .clone()
        .unwrap_or_else(|| DEFAULT_CONFIG.into());
    let cfg = EthercatConfig::load(&path)
        .context("loading the ethercat configuration")
        .config_error()?;
    let limits = cfg
        .joint_limits()
        .context("matching drives to the robot model")
        .config_error()?;
    if let Err(e) = cfg.rt.apply() {
        tracing::warn!(error = %e, "real-time settings not applied; continuing without them");
    }
    let mut cycle =
        Cycle::new(&CycleConfig::from_config(&cfg, &limits)).context("building the cycle")?;
    let n = cycle.len();

    let mut stage = Stage::builder("ethercat")
        .namespace(ns.clone())
        .create()
        .context("creating the ethercat stage")?;
    let mut backend: Box<dyn Backend> = match cfg.backend {
        BackendKind::Sim => Box::new(
            SimBackend::new(stage.node(), &ns, cfg.sim.answer_timeout_us)
                .context("opening the sim bus")?,
        ),
        BackendKind::Ethercrab => {
            let ec = cfg
                .ethercrab
                .as_ref()
                .context("backend ethercrab needs [ethercrab]")?;
            Box::new(
                EthercrabBackend::start(ec, &cfg.drives, cfg.mode.code())
                    .context("bringing up the EtherCAT bus")?,
            )
        }
    };
    let mut joint_state = topics::JOINT_STATE.publisher(stage.node(), &ns)?;
    let cycle_event = topics::CYCLE.notifier(stage.node(), &ns)?;
    let commands = topics::JOINT_COMMAND.subscriber(stage.node(), &ns, 4)?;
    let timer = PeriodicTimer::new(Duration::from_micros(cfg.cycle_period_us))?;
    let token = stage.attach(&timer)?;
    tracing::info!(%ns, backend = backend.name(), drives = n, config = %path.display(), "ethercat stage running");
    stage.ready()?;

    let mut outputs = [DriveOutputs::default(); MAX_JOINTS];
    let mut inputs = [DriveInputs::default(); MAX_JOINTS];
    let mut last_state = StageState::Ready;
    let mut last_logged_fault = 0u64;
    loop {
        match stage.wait(None)? {
            Wake::Terminate(sig) => {
                tracing::info!(sig, "terminating");
                break;
            }
            Wake::Ready(r) if r.contains(token) => {
                let Some(tick) = timer.try_tick()? else {
                    continue;
                };
                let started = stage.begin_cycle();
                if tick.missed > 0 {
                    stage.add_deadline_misses(tick.missed);
                    cycle.add_overruns(tick.missed);
                }
                // Cycle numbers start at 1 (0 means "no cycle" in JointState::cmd_cycle).
                let k = tick.index + 1;
                let cmd = commands.latest()?;
                let misses_before = cycle.counters().deadline_misses;
                cycle.prepare(k, cmd.as_ref(), &mut outputs);
                let status = backend
                    .exchange(k, tick.scheduled_ns, &outputs[..n], &mut inputs[..n])
                    .context("bus exchange")?;
                let state_msg = cycle.finish(k, tick.scheduled_ns, &inputs[..n], status);
                joint_state.send(state_msg)?;
                cycle_event
                    .notify()
                    .map_err(|e| anyhow::anyhow!("notifying the cycle event: {e:?}"))?;
                let missed = cycle.counters().deadline_misses > misses_before + tick.missed
                    || !status_ok(status);
                let state = cycle.stage_state();
                if state != last_state {
                    tracing::info!(from = %last_state, to = %state, cycle = k, "stage state");
                    if state == StageState::Fault && k > last_logged_fault + 1000 {
                        last_logged_fault = k;
                        for i in 0..n {
                            let d = cycle.inputs()[i];
                            tracing::warn!(
                                drive = i,
                                state = cycle.drive_state(i).as_str(),
                                error_code = d.error_code,
                                "drive"
                            );
                        }
                    }
                    if state == StageState::Fault {
                        let code = cycle
                            .inputs()
                            .iter()
                            .map(|d| d.error_code)
                            .find(|c| *c != 0);
                        stage.set_error_code(u32::from(code.unwrap_or(0)));
                    }
                    stage.set_state(state);
                    last_state = state;
                }
                stage.end_cycle(started, k, missed);
            }
            _ => {}
        }
    }
    stage.shutdown();
    Ok(())
}

fn status_ok(s: ExchangeStatus) -> bool {
    s.working_counter_ok
}
