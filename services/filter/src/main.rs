//! `touchplan-filter`: the filter stage. Woken by the cycle event of the ethercat stage, it
//! takes the newest tactile sample of every contact module (zero-order hold), runs it through
//! the module's [`ContactFilter`] (low-pass, direction filter, threshold eq. (35)) and
//! publishes the `ContactForce` of cycle k, then notifies the planner.
//!
//! Stale or missing tactile data gives a contact flagged STALE with zero forces (never an old
//! force as a new one) and resets that module's filter, which warm-starts again on the next
//! fresh sample.

use anyhow::Context;
use clap::Parser;
use nalgebra::Vector3;
use std::path::PathBuf;
use touchplan_filter::{ContactFilter, ContactFilterConfig};
use touchplan_ipc::{
    Contact, ContactForce, MAX_CONTACTS, Stage, StageState, TactileSample, Wake, cli::CommonArgs,
    monotonic_ns, topics,
};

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

/// One module's state: its filter and the newest sample (zero-order hold).
struct ModuleState {
    filter: ContactFilter,
    newest: Option<TactileSample>,
    arrived_ns: u64,
    primed: bool,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    args.common.init_logging("filter");
    let ns = args.common.namespace()?;
    let path = args
        .common
        .config
        .clone()
        .unwrap_or_else(|| PathBuf::from("config/filter/default.toml"));
    let config = ContactFilterConfig::from_toml_file(&path)
        .with_context(|| format!("loading the filter configuration {}", path.display()))?;
    let n_modules = (args.modules as usize).clamp(1, MAX_CONTACTS);
    let mut modules = Vec::with_capacity(n_modules);
    for _ in 0..n_modules {
        modules.push(ModuleState {
            filter: ContactFilter::new(&config).with_context(|| path.display().to_string())?,
            newest: None,
            arrived_ns: 0,
            primed: false,
        });
    }
    let stale_ns = (args.stale_ms * 1e6) as u64;

    let mut stage = Stage::builder("filter").namespace(ns.clone()).create()?;
    let node = stage.node();
    let tactile = topics::TACTILE.subscriber(node, &ns, 16)?;
    let joints = topics::JOINT_STATE.subscriber(node, &ns, 1)?;
    let cycle = topics::CYCLE.listener(node, &ns)?;
    let mut out = topics::CONTACT_FORCE.publisher(node, &ns)?;
    let ready = topics::CONTACT_FORCE_EVENT.notifier(node, &ns)?;
    let token = stage.attach(&cycle)?;
    stage.set_state(StageState::Ready);
    tracing::info!(config = %path.display(), modules = n_modules, "filter stage ready");

    let mut degraded = false;
    loop {
        match stage.wait(None)? {
            Wake::Terminate(sig) => {
                tracing::info!(sig, "terminating");
                break;
            }
            Wake::Ready(r) if r.contains(token) => {
                cycle.try_wait(|_| {})?;
                let started = stage.begin_cycle();
                let Some(js) = joints.latest()? else {
                    continue;
                };
                let now = monotonic_ns();
                tactile.for_each(|s| {
                    if let Some(m) = modules.get_mut(s.module as usize) {
                        m.newest = Some(*s);
                        m.arrived_ns = now;
                    }
                })?;
                let mut msg = ContactForce {
                    count: n_modules as u32,
                    ..Default::default()
                };
                msg.header.cycle = js.header.cycle;
                msg.header.t_cycle_ns = js.header.t_cycle_ns;
                let mut any_stale = false;
                for (i, m) in modules.iter_mut().enumerate() {
                    let c = &mut msg.contacts[i];
                    c.module = i as u32;
                    let fresh = m.newest.filter(|s| {
                        s.flags & TactileSample::VALID != 0
                            && now.saturating_sub(s.header.t_produced_ns) <= stale_ns
                    });
                    let Some(s) = fresh else {
                        // No fresh data: no contact, flagged; the filter restarts warm later.
                        c.flags = Contact::STALE;
                        if m.primed {
                            m.filter.reset();
                            m.primed = false;
                        }
                        any_stale = true;
                        continue;
                    };
                    let f = m.filter.step(Vector3::from(s.force_world));
                    m.primed = true;
                    c.source_seq = s.header.seq;
                    c.source_t_ns = s.header.t_produced_ns;
                    c.force_sen = f.f_sen.into();
                    c.force_p = f.f_p.into();
                    c.contact_point = s.contact_point;
                    c.flags = Contact::VALID;
                    if config.apply_threshold {
                        c.flags |= Contact::THRESHOLD_APPLIED;
                    }
                    if f.f_sen.norm() > config.threshold_n {
                        c.flags |= Contact::IN_CONTACT;
                    }
                    if s.flags & TactileSample::SATURATED != 0 {
                        c.flags |= Contact::SATURATED;
                    }
                }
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
            _ => {}
        }
    }
    stage.shutdown();
    Ok(())
}
