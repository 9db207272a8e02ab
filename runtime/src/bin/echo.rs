//! `touchplan-ipc-echo`: a conformance tool. Subscribes to every topic of the registry in
//! `<namespace>/ping` and republishes every sample, unchanged, on the same topic in
//! `<namespace>/pong`. Tests use it to pass every sample type through a second process; users
//! can use it to check that a client in another language mirrors the layouts.

use anyhow::Context;
use clap::Parser;
use std::time::Duration;
use touchplan_ipc::Namespace;
use touchplan_ipc::registry::{self, Open};
use touchplan_runtime::{PeriodicTimer, Stage, StageState, Wake, cli::CommonArgs};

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

    let mut relays = Vec::new();
    for t in registry::TOPICS {
        let node = stage.node();
        let sub = t
            .subscribe(node, &ping, 16, Open::OrCreate)
            .with_context(|| t.name(&ping))?
            .context("a created service exists")?;
        let publisher = t.publisher(node, &pong).with_context(|| t.name(&pong))?;
        relays.push((sub, publisher));
    }
    let timer = PeriodicTimer::new(Duration::from_millis(1))?;
    let token = stage.attach(&timer)?;
    stage.ready()?;
    stage.set_state(StageState::Running);
    tracing::info!(%ns, topics = relays.len(), "echo running");
    loop {
        match stage.wait(None)? {
            Wake::Terminate(sig) => {
                tracing::info!(sig, "terminating");
                break;
            }
            Wake::Ready(r) if r.contains(token) => {
                timer.try_tick()?;
                for (sub, publisher) in &mut relays {
                    while let Some(s) = sub.receive()? {
                        publisher.send_unstamped(&s)?;
                    }
                }
            }
            _ => {}
        }
    }
    drop(relays);
    stage.shutdown();
    Ok(())
}
