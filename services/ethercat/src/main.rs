//! `touchplan-ethercat`: the 1 kHz cycle master stage (see the library docs).
//!
//! The loop: at every tick of the (steerable) cycle timer, the newest `JointCommand` goes
//! through the [`Cycle`] into the drive outputs, the backend exchanges them, and the inputs
//! become `JointState` k, followed by the cycle event. Until the bus is up the first time the
//! stage is Starting and publishes nothing (the backend brings the bus up within each tick's
//! time budget); Ready follows. After a bus loss the drives stay disabled until an explicit
//! power-on: a `power/command` cut followed by an energize (the supervisor's `touchplan power
//! on`), seen after the loss.

use anyhow::Context;
use clap::Parser;
use touchplan_drive::{AxisInputs, AxisOutputs};
use touchplan_ethercat::backend::Backend;
use touchplan_ethercat::backend::ethercrab::EthercrabBackend;
use touchplan_ethercat::backend::sim::SimBackend;
use touchplan_ethercat::clock::SteeredTimer;
use touchplan_ethercat::config::{BackendKind, EthercatConfig};
use touchplan_ethercat::cycle::{Cycle, CycleConfig};
use touchplan_ethercat::errors;
use touchplan_ipc::{MAX_JOINTS, StageState, topics};
use touchplan_runtime::cli::CommonArgs;
use touchplan_runtime::exit::ConfigContext;
use touchplan_runtime::{Stage, Wake};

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

const DEFAULT_CONFIG: &str = "config/ethercat/sim.toml";

/// The explicit power-on after a bus loss: a cut, then an energize, on `power/command`.
#[derive(Debug, Default)]
struct PowerWatch {
    saw_cut: bool,
    was_inhibited: bool,
}

impl PowerWatch {
    /// Feeds one `PowerCommand`; true when the drives may be enabled again.
    fn feed(&mut self, energize: bool, inhibited: bool) -> bool {
        if inhibited && !self.was_inhibited {
            self.saw_cut = false; // only commands after the loss count
        }
        self.was_inhibited = inhibited;
        if !inhibited {
            return false;
        }
        if !energize {
            self.saw_cut = true;
            false
        } else {
            self.saw_cut
        }
    }
}

fn main() -> std::process::ExitCode {
    touchplan_runtime::exit::main_with(run)
}

fn run() -> anyhow::Result<()> {
    let args: Args = touchplan_runtime::exit::parse_args();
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
            Box::new(EthercrabBackend::start(&cfg).context("opening the EtherCAT bus")?)
        }
    };
    let mut joint_state = topics::JOINT_STATE.publisher(stage.node(), &ns)?;
    let cycle_event = topics::CYCLE.notifier(stage.node(), &ns)?;
    let commands = topics::JOINT_COMMAND.subscriber(stage.node(), &ns, 4)?;
    let power = topics::POWER_COMMAND.subscriber(stage.node(), &ns, 16)?;
    let mut timer =
        SteeredTimer::new(cfg.cycle_period_us * 1000).context("creating the cycle timer")?;
    let token = stage.attach_fd(timer.fd())?;
    tracing::info!(%ns, backend = backend.name(), drives = n, config = %path.display(), "ethercat stage starting");

    let mut outputs = [AxisOutputs::default(); MAX_JOINTS];
    let mut inputs = [AxisInputs::default(); MAX_JOINTS];
    let mut started = false;
    let mut last_state = StageState::Starting;
    let mut last_logged_fault = 0u64;
    let mut watch = PowerWatch::default();
    let mut trust = touchplan_ipc::trust::Trust::open(stage.node(), &ns)?;
    // State changes and deadline misses in words, once per episode (a busy host must not flood
    // the log with a line per change).
    let mut state_log = touchplan_runtime::episodes::StateLog::new();
    let mut miss_log = touchplan_runtime::episodes::MissLog::new();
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
                let started_at = stage.begin_cycle();
                // Cycle numbers start at 1 (0 means "no cycle" in JointState::cmd_cycle).
                let k = tick.index + 1;
                if !started {
                    // The bus is brought up within the tick's budget; nothing is published.
                    outputs = [AxisOutputs::default(); MAX_JOINTS];
                    backend
                        .exchange(k, tick.scheduled_ns, &outputs[..n], &mut inputs[..n])
                        .context("bringing up the bus")?;
                    stage.set_error_code(backend.error_code());
                    timer.steer(backend.take_tick_correction_ns())?;
                    if backend.bus_up() {
                        started = true;
                        stage.ready()?;
                        last_state = StageState::Ready;
                        tracing::info!(cycle = k, "ethercat stage ready");
                    }
                    stage.end_cycle(started_at, k, false);
                    continue;
                }
                if tick.missed > 0 {
                    stage.add_deadline_misses(tick.missed);
                    cycle.add_overruns(tick.missed);
                }
                let inhibited = cycle.enable_inhibited();
                let mut permit = false;
                trust.refresh()?;
                // Only the supervisor's instance commands power, only the planner's instance
                // commands the joints (others are counted as forged and skipped).
                power.for_each_trusted(&trust, |p| {
                    permit |= watch.feed(p.energize != 0, inhibited)
                })?;
                if permit {
                    tracing::info!(
                        cycle = k,
                        "power commanded on after the bus loss: drives may enable"
                    );
                    cycle.permit_enable();
                }
                let cmd = commands.latest_trusted(&trust)?;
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
                timer.steer(backend.take_tick_correction_ns())?;
                let missed = cycle.counters().deadline_misses > misses_before + tick.missed
                    || !status.working_counter_ok;
                let code = if cycle.bus_lost() {
                    match backend.error_code() {
                        0 => errors::BUS_LOST,
                        c => c,
                    }
                } else if cycle.enable_inhibited() {
                    errors::ENABLE_INHIBITED
                } else if cycle.any_fault() {
                    cycle
                        .inputs()
                        .iter()
                        .map(|d| u32::from(d.error_code))
                        .find(|c| *c != 0)
                        .unwrap_or(0)
                } else {
                    backend.error_code()
                };
                stage.set_error_code(code);
                miss_log.misses(
                    u64::from(missed),
                    if status.working_counter_ok {
                        "this stage's cycle"
                    } else {
                        "the bus exchange"
                    },
                    tick.scheduled_ns,
                );
                let state = cycle.stage_state();
                state_log.end_if_quiet(tick.scheduled_ns);
                if state != last_state {
                    state_log.change(
                        last_state,
                        state,
                        why_state(state_msg.flags, code),
                        tick.scheduled_ns,
                    );
                    if state == StageState::Fault && k > last_logged_fault + 1000 {
                        last_logged_fault = k;
                        for i in 0..n {
                            let d = cycle.inputs()[i];
                            tracing::warn!(
                                drive = i,
                                state = cycle.drive_state(i).as_str(),
                                error_code = d.error_code,
                                bus_lost = cycle.bus_lost(),
                                "drive"
                            );
                        }
                    }
                    stage.set_state(state);
                    last_state = state;
                }
                stage.end_cycle(started_at, k, missed);
            }
            _ => {}
        }
    }
    if let Some(r) = backend.report() {
        tracing::info!(counters = %r, "bus");
    }
    let c = cycle.counters();
    tracing::info!(
        cycles = stage.heartbeat().cycles,
        deadline_misses = c.deadline_misses,
        overruns = c.overruns,
        bus_misses = c.bus_misses,
        bus_lost = c.bus_lost,
        "cycle"
    );
    stage.shutdown();
    Ok(())
}

/// Why the stage is in its state, in words (for the state log), from the joint state's flags
/// and the error code.
fn why_state(flags: u32, code: u32) -> &'static str {
    use touchplan_ipc::JointState as J;
    if flags & J::BUS_LOST != 0 {
        "the bus is lost"
    } else if flags & J::ENABLE_INHIBITED != 0 {
        "drives held disabled after a bus loss until power is commanded on"
    } else if flags & J::FAULT != 0 {
        "a drive reports a fault"
    } else if flags & J::INPUTS_STALE != 0 {
        "the bus exchange failed (inputs stale)"
    } else if flags & J::HOLDING != 0 {
        "joint commands late: holding"
    } else if code != 0 {
        "error code set"
    } else {
        ""
    }
}

#[cfg(test)]
mod tests {
    use super::PowerWatch;

    #[test]
    fn power_on_needs_a_cut_then_an_energize_after_the_loss() {
        let mut w = PowerWatch::default();
        assert!(!w.feed(true, false), "no inhibit, nothing to permit");
        assert!(!w.feed(false, false));
        // a cut before the loss does not count
        assert!(!w.feed(true, true), "energize without a cut after the loss");
        assert!(!w.feed(false, true));
        assert!(w.feed(true, true));
    }
}
