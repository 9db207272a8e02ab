//! `touchplan-ecat-emu`: an EtherCAT SubDevice emulator on a raw socket (see the library docs).
//!
//! ```sh
//! touchplan-ecat-emu --interface ecs0 --topology bus.toml      # or: --drives 2
//! ```
//!
//! Prints one JSON line `{"ready": ...}` when it listens, then obeys control commands on stdin
//! (`touchplan_ecat_emu::runner`), answering `stats` with one JSON line each.

use anyhow::Context;
use clap::Parser;
use std::io::BufRead;
use touchplan_ecat_emu::bus::{Bus, ETHERTYPE};
use touchplan_ecat_emu::device::{DeviceSpec, Topology};
use touchplan_ecat_emu::net::RawSocket;
use touchplan_ecat_emu::runner::{self, RunOptions};

#[derive(Parser)]
#[command(
    version,
    about = "EtherCAT SubDevice emulator (CiA 402 drives, couplers, I/O) on raw Ethernet"
)]
struct Args {
    /// The network interface (needs CAP_NET_RAW).
    #[arg(long)]
    interface: String,
    /// Topology file (TOML, `[[subdevice]]` entries); default: `--drives` one-axis drives.
    #[arg(long)]
    topology: Option<std::path::PathBuf>,
    /// Number of one-axis drives when no topology is given.
    #[arg(long, default_value_t = 1)]
    drives: usize,
    /// Spin on the socket (one busy CPU, lower latency).
    #[arg(long)]
    busy_poll: bool,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let specs = match &args.topology {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading the topology {}", p.display()))?;
            Topology::parse(&text)
                .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?
                .subdevice
        }
        None => (0..args.drives)
            .map(|i| DeviceSpec::drive(&format!("EMU-DRIVE-{i}")))
            .collect(),
    };
    let sock = RawSocket::open(&args.interface, ETHERTYPE)
        .with_context(|| format!("opening a raw socket on {}", args.interface))?;
    let mut bus = Bus::new(&specs, runner::now_ns());
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("control".into())
        .spawn(move || {
            let stdin = std::io::stdin();
            for line in stdin.lock().lines() {
                let Ok(line) = line else { break };
                if line.trim().is_empty() {
                    continue;
                }
                match runner::parse_control(&line) {
                    Ok(c) => {
                        if tx.send(c).is_err() {
                            break;
                        }
                    }
                    Err(e) => eprintln!("touchplan-ecat-emu: {e}"),
                }
            }
            let _ = tx.send(runner::Control::Quit);
        })
        .context("spawning the control thread")?;
    println!(
        "{}",
        serde_json::json!({"ready": {"interface": args.interface, "subdevices": specs.len()}})
    );
    let mut out = std::io::stdout();
    runner::run(
        &mut bus,
        &sock,
        &rx,
        &mut out,
        RunOptions {
            busy_poll: args.busy_poll,
            ..Default::default()
        },
    )
    .context("running the bus")
}
