//! `touchplan-filter`: the filter stage. Woken by the cycle event of the ethercat stage, it
//! takes the newest tactile sample of every contact module (zero-order hold), runs it through
//! the module's [`ContactFilter`] (low-pass, direction filter, threshold eq. (35)) and
//! publishes the `ContactForce` of cycle k, then notifies the planner.
//!
//! Stale or missing tactile data gives a contact flagged STALE with zero forces (never an old
//! force as a new one) and resets that module's filter, which warm-starts again on the next
//! fresh sample.
#![forbid(unsafe_code)]

use anyhow::Context;
use clap::Parser;
use touchplan_filter::ContactFilterConfig;
use touchplan_filter::stage::ContactStage;
use touchplan_ipc::exit::ConfigContext;
use touchplan_ipc::{Stage, StageState, Wake, cli::CommonArgs, monotonic_ns, topics};

#[global_allocator]
static ALLOC: touchplan_ipc::alloc::CyclicAlloc = touchplan_ipc::alloc::CyclicAlloc;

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
    touchplan_ipc::exit::main_with(run)
}

fn run() -> anyhow::Result<()> {
    let args: Args = touchplan_ipc::exit::parse_args();
    args.common.init_logging("filter");
    let ns = args.common.namespace()?;
    let path = args
        .common
        .config
        .clone()
        .unwrap_or_else(|| touchplan_ipc::cli::default_config("config/filter/default.toml"));
    let config = ContactFilterConfig::from_toml_file(&path)
        .with_context(|| format!("loading the filter configuration {}", path.display()))
        .config_error()?;
    let stale_ns = (args.stale_ms * 1e6) as u64;
    let mut contacts = ContactStage::new(&config, args.modules as usize, stale_ns)
        .with_context(|| path.display().to_string())
        .config_error()?;
    let mut stage = Stage::builder("filter").namespace(ns.clone()).create()?;
    let node = stage.node();
    let tactile = topics::TACTILE.subscriber(node, &ns, 16)?;
    let joints = topics::JOINT_STATE.subscriber(node, &ns, 1)?;
    let mut trust = touchplan_ipc::trust::Trust::open(node, &ns)?;
    let cycle = topics::CYCLE.listener(node, &ns)?;
    // A warm standby waits here until the supervisor promotes it (its twin died).
    if !stage.standby()? {
        stage.shutdown();
        return Ok(());
    }
    let node = stage.node();
    let mut out = topics::CONTACT_FORCE.publisher(node, &ns)?;
    let ready = topics::CONTACT_FORCE_EVENT.notifier(node, &ns)?;
    // Woken by the cycle event; at every wake (the event, or the heartbeat tick) the listener
    // is drained and the newest joint state looked at: a lost event wake-up (iceoryx2 0.10,
    // ipc/tests/lost_wakeup.rs) delays a cycle by one heartbeat period, never stalls the stage.
    stage.attach(&cycle)?;
    stage.ready()?;
    tracing::info!(config = %path.display(), modules = args.modules, "filter stage ready");

    let mut degraded = false;
    loop {
        match stage.wait(None)? {
            Wake::Terminate(sig) => {
                tracing::info!(sig, "terminating");
                break;
            }
            Wake::Ready(_) => {
                cycle.try_wait(|_| {})?;
                let started = stage.begin_cycle();
                trust.refresh()?;
                let Some(js) = joints.latest_trusted(&trust)? else {
                    continue;
                };
                tactile.for_each_trusted(&trust, |s| contacts.hold(s))?;
                let (msg, any_stale) = contacts.cycle(&js, monotonic_ns());
                out.send(msg)?;
                ready.notify()?;
                stage.end_cycle(started, js.header.cycle, false);
                if any_stale != degraded {
                    degraded = any_stale;
                    if degraded {
                        tracing::warn!("tactile data stale: publishing no contact");
                    }
                }
                let want = if degraded {
                    StageState::Degraded
                } else {
                    StageState::Running
                };
                stage.set_state(want);
            }
            Wake::Deadline => {}
        }
    }
    stage.shutdown();
    Ok(())
}
