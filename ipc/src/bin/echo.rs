//! `touchplan-ipc-echo`: a conformance tool. Subscribes to every touchplan topic in
//! `<namespace>/ping` and republishes every sample, unchanged, on the same topic in
//! `<namespace>/pong`. Tests use it to pass every sample type through a second process; users
//! can use it to check that a client in another language mirrors the layouts.

use anyhow::Context;
use clap::Parser;
use std::time::Duration;
use touchplan_ipc::{Namespace, PeriodicTimer, Stage, StageState, Wake, cli::CommonArgs, topics};

#[derive(Parser)]
#[command(
    version,
    about = "Republish every touchplan topic from <ns>/ping on <ns>/pong"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    args.common.init_logging("echo");
    let ns = args.common.namespace()?;
    let ping = Namespace::new(&format!("{ns}/ping"))?;
    let pong = Namespace::new(&format!("{ns}/pong"))?;
    let mut stage = Stage::builder("echo")
        .namespace(ns.clone())
        .create()
        .context("creating the echo stage")?;

    macro_rules! relays {
        ($($t:ident),*) => {{
            let node = stage.node();
            ( $( (
                topics::$t.subscriber(node, &ping, 16).context(stringify!($t))?,
                topics::$t.publisher(node, &pong).context(stringify!($t))?,
            ), )* )
        }};
    }
    let (
        mut r0,
        mut r1,
        mut r2,
        mut r3,
        mut r4,
        mut r5,
        mut r6,
        mut r7,
        mut r8,
        mut r9,
        mut r10,
        mut r11,
        mut r12,
    ) = relays!(
        CAN_BUS,
        TACTILE,
        CONTACT_FORCE,
        JOINT_STATE,
        JOINT_COMMAND,
        PLANNER_STATUS,
        TASK_GOAL,
        POWER_COMMAND,
        RELAY_STATE,
        PROCESS_DATA_OUT,
        PROCESS_DATA_IN,
        SIM_CONTROL,
        HEARTBEAT
    );
    let timer = PeriodicTimer::new(Duration::from_millis(1))?;
    let token = stage.attach(&timer)?;
    stage.set_state(StageState::Running);
    tracing::info!(%ns, "echo running");
    macro_rules! pump {
        ($($r:ident),*) => { $( while let Some(v) = $r.0.next()? { $r.1.send_unstamped(v)?; } )* };
    }
    loop {
        match stage.wait(None)? {
            Wake::Terminate(sig) => {
                tracing::info!(sig, "terminating");
                break;
            }
            Wake::Ready(r) if r.contains(token) => {
                timer.try_tick()?;
                pump!(r0, r1, r2, r3, r4, r5, r6, r7, r8, r9, r10, r11, r12);
            }
            _ => {}
        }
    }
    stage.shutdown();
    Ok(())
}
