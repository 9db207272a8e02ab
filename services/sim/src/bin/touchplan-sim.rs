//! `touchplan-sim`: the hardware stand-in stage. Answers every `ProcessDataOut` of the ethercat
//! stage with one `ProcessDataIn` (one 1 ms physics step), sends the tactile module's CAN
//! frames on the sim bus, obeys the power relay's dead-man refresh and `SimControl`, and
//! publishes its drive guard (`sim/drive_guard`: what a drive would refuse, counted).
//!
//! `--power always-on` energizes the relay permanently: run the sim and the ethercat stage
//! without a supervisor (that is what the earlier stages' tests do).

use anyhow::Context;
use clap::Parser;
use std::time::Duration;
use touchplan_ipc::exit::ConfigContext;
use touchplan_ipc::{
    PeriodicTimer, Stage, StageState, Wake, cli::CommonArgs, monotonic_ns, topics,
};
use touchplan_sim::{PowerMode, Sim, SimConfig};

#[global_allocator]
static ALLOC: touchplan_ipc::alloc::CyclicAlloc = touchplan_ipc::alloc::CyclicAlloc;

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

/// The drive guard is published every this many exchanges (and at every violation).
const GUARD_PERIOD: u64 = 10;

/// No exchange for this long: the stage reports Ready instead of Running.
const IDLE_NS: u64 = 100_000_000;

fn main() -> std::process::ExitCode {
    touchplan_ipc::exit::main_with(run)
}

fn run() -> anyhow::Result<()> {
    let args: Args = touchplan_ipc::exit::parse_args();
    args.common.init_logging("sim");
    let ns = args.common.namespace()?;
    let path = args
        .common
        .config
        .clone()
        .unwrap_or_else(|| "config/sim/default.toml".into());
    let mut config = SimConfig::load(&path)
        .with_context(|| format!("loading {}", path.display()))
        .config_error()?;
    if let Some(p) = args.power {
        config.file.power.mode = p;
    }
    let seed = args.seed.unwrap_or(config.file.seed);
    let mut sim = Sim::new(&config, seed)
        .context("building the simulator")
        .config_error()?;

    let mut stage = Stage::builder("sim")
        .namespace(ns.clone())
        .create()
        .context("creating the sim stage")?;
    let node = stage.node();
    let pd_out = topics::PROCESS_DATA_OUT.subscriber(node, &ns, 2)?;
    let pd_out_event = topics::PROCESS_DATA_OUT_EVENT.listener(node, &ns)?;
    let mut pd_in = topics::PROCESS_DATA_IN.publisher(node, &ns)?;
    let pd_in_event = topics::PROCESS_DATA_IN_EVENT.notifier(node, &ns)?;
    let mut can = topics::CAN_BUS.publisher(node, &ns)?;
    let can_event = topics::CAN_BUS_EVENT.notifier(node, &ns)?;
    let power = topics::POWER_COMMAND.subscriber(node, &ns, 16)?;
    let mut relay = topics::RELAY_STATE.publisher(node, &ns)?;
    let control = topics::SIM_CONTROL.subscriber(node, &ns, 32)?;
    let mut trust = touchplan_ipc::trust::Trust::open(node, &ns)?;
    let mut guard = topics::DRIVE_GUARD.publisher(node, &ns)?;
    let timer = PeriodicTimer::new(Duration::from_millis(1))?;
    stage.attach(&pd_out_event)?;
    let timer_token = stage.attach(&timer)?;

    let publish_period_ns = (config.file.power.publish_period_ms * 1e6) as u64;
    let mut last_relay_publish = 0u64;
    let mut last_exchange = 0u64;
    let mut bad_controls = 0u64;
    relay.send(sim.relay_state())?;
    stage.ready()?;
    tracing::info!(%ns, seed, power = ?config.file.power.mode, drives = sim.drive_count(), "sim ready");

    loop {
        let wake = stage.wait(None)?;
        let r = match wake {
            Wake::Terminate(sig) => {
                tracing::info!(sig, "terminating");
                break;
            }
            Wake::Ready(r) => r,
            Wake::Deadline => continue,
        };
        let now = monotonic_ns();
        let mut relay_changed = false;
        // The relay listens to the supervisor's instance only: a forged energize (a process of
        // the same user filling in power/command after the supervisor died) keeps nothing on.
        trust.refresh()?;
        power.for_each_trusted(&trust, |cmd| relay_changed |= sim.power_command(cmd, now))?;
        relay_changed |= sim.poll_relay(now);
        control.for_each(|c| {
            if sim.control(c).is_err() {
                bad_controls += 1;
            }
        })?;

        // At every wake (its 1 ms timer included), not only on the event: a lost event wake-up
        // (iceoryx2 0.10, ipc/tests/lost_wakeup.rs) would leave the ethercat stage unanswered.
        {
            pd_out_event
                .try_wait(|_| {})
                .map_err(|e| anyhow::anyhow!("draining the process data event: {e:?}"))?;
            while let Some(out) = pd_out.next()? {
                let started = stage.begin_cycle();
                let now = monotonic_ns();
                let was_powered = sim.powered();
                let violations = sim.guard().violations();
                let (answer, frames) = sim.exchange(&out, now);
                relay_changed |= was_powered != sim.powered();
                if let Some(answer) = answer {
                    pd_in.send(answer)?;
                    pd_in_event
                        .notify()
                        .map_err(|e| anyhow::anyhow!("notifying process data in: {e:?}"))?;
                }
                let g = sim.guard();
                if g.violations() != violations || g.exchanges.is_multiple_of(GUARD_PERIOD) {
                    guard.send(*g)?;
                }
                for f in frames.frames() {
                    can.send(*f)?;
                }
                if !frames.is_empty() {
                    can_event
                        .notify()
                        .map_err(|e| anyhow::anyhow!("notifying the CAN bus: {e:?}"))?;
                }
                stage.end_cycle(started, out.header.cycle, false);
                last_exchange = now;
                if stage.state() != StageState::Running {
                    stage.set_state(StageState::Running);
                    tracing::info!("exchanges arriving: running");
                }
            }
        }
        if r.contains(timer_token) {
            timer.try_tick()?;
            if stage.state() == StageState::Running && now.saturating_sub(last_exchange) > IDLE_NS {
                stage.set_state(StageState::Ready);
                tracing::info!("no exchange for 100 ms: ready");
            }
        }
        if relay_changed || now.saturating_sub(last_relay_publish) >= publish_period_ns {
            if relay_changed {
                let s = sim.relay_state();
                let reason = touchplan_ipc::names::RELAY_REASON
                    .name_of(i64::from(s.reason))
                    .unwrap_or("unknown");
                if s.energized != 0 {
                    tracing::info!("relay energized");
                } else {
                    tracing::info!(reason, "relay off");
                }
            }
            relay.send(sim.relay_state())?;
            last_relay_publish = now;
        }
    }
    let g = sim.guard();
    if g.violations() > 0 {
        tracing::error!(
            over_velocity = g.over_velocity,
            outside_range = g.outside_range,
            position_jumps = g.position_jumps,
            "drive guard: invalid drive outputs were sent"
        );
    }
    if bad_controls > 0 {
        tracing::warn!(bad_controls, "SimControl commands refused");
    }
    stage.shutdown();
    Ok(())
}
