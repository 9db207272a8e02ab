//! `touchplan-test-mute`: a stand-in filter or planner for the fault-injection tests that works
//! for `--mute-after-ms`, then stops publishing and stops completing cycles, but stays alive and
//! keeps beating Running: a stage that stalls without dying (a deadlocked worker, a logic bug
//! waiting for an input that never matches). Only the first instance mutes (`--once-file`
//! records it), so the supervisor's restart is seen to work.
//!
//! As `--role filter` it publishes a `ContactForce` without contacts for every cycle; as
//! `--role planner` a zero-velocity `JointCommand` for every cycle.

use clap::{Parser, ValueEnum};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use touchplan_ipc::{ContactForce, JointCommand, MAX_JOINTS, StageState, topics};
use touchplan_runtime::{Stage, Wake, cli::CommonArgs};

#[derive(Clone, Copy, ValueEnum)]
enum Role {
    Filter,
    Planner,
}

#[derive(Parser)]
#[command(about = "A filter or planner that stalls without dying (fault-injection tests)")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// The stage it stands in for.
    #[arg(long, value_enum)]
    role: Role,
    /// Work this long, then stall.
    #[arg(long, default_value_t = 1000)]
    mute_after_ms: u64,
    /// Stall only if this file does not exist yet (and create it).
    #[arg(long)]
    once_file: PathBuf,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let name = match args.role {
        Role::Filter => "filter",
        Role::Planner => "planner",
    };
    args.common.init_logging(name);
    let ns = args.common.namespace()?;
    let will_mute = !args.once_file.exists();
    if will_mute {
        std::fs::write(&args.once_file, b"muted once\n")?;
    }
    let mut stage = Stage::builder(name).namespace(ns.clone()).create()?;
    let joint_state = topics::JOINT_STATE.subscriber(stage.node(), &ns, 1)?;
    let cycle = topics::CYCLE.listener(stage.node(), &ns)?;
    let cycle_token = stage.attach(&cycle)?;
    let mut contact = match args.role {
        Role::Filter => Some((
            topics::CONTACT_FORCE.publisher(stage.node(), &ns)?,
            topics::CONTACT_FORCE_EVENT.notifier(stage.node(), &ns)?,
        )),
        Role::Planner => None,
    };
    let mut commands = match args.role {
        Role::Planner => Some(topics::JOINT_COMMAND.publisher(stage.node(), &ns)?),
        Role::Filter => None,
    };
    stage.ready()?;
    let started = Instant::now();
    let mute_at = Duration::from_millis(args.mute_after_ms);
    let mut muted = false;
    loop {
        match stage.wait(None)? {
            Wake::Terminate(_) => break,
            Wake::Ready(r) if r.contains(cycle_token) => {
                cycle.try_wait(|_| {})?;
            }
            _ => continue,
        }
        if will_mute && started.elapsed() >= mute_at {
            if !muted {
                tracing::warn!("muted: beating Running, publishing nothing");
                muted = true;
            }
            continue;
        }
        let Some(js) = joint_state.latest()? else {
            continue;
        };
        let t0 = stage.begin_cycle();
        if let Some((publisher, event)) = contact.as_mut() {
            let mut cf = ContactForce::default();
            cf.header.cycle = js.header.cycle;
            cf.header.t_cycle_ns = js.header.t_cycle_ns;
            publisher.send(cf)?;
            event
                .notify()
                .map_err(|e| anyhow::anyhow!("notifying the contact force: {e:?}"))?;
        }
        if let Some(publisher) = commands.as_mut() {
            let mut cmd = JointCommand {
                count: (js.count as usize).min(MAX_JOINTS) as u32,
                mode: JointCommand::VELOCITY,
                ..Default::default()
            };
            cmd.header.cycle = js.header.cycle;
            cmd.header.t_cycle_ns = js.header.t_cycle_ns;
            cmd.position = js.position;
            publisher.send(cmd)?;
        }
        stage.end_cycle(t0, js.header.cycle, false);
        stage.set_state(StageState::Running);
    }
    stage.shutdown();
    Ok(())
}
