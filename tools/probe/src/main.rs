//! `touchplan-probe`: measuring tools. `touchplan-probe clock` runs the 1 kHz timer beside
//! cyclictest, with and without SCHED_FIFO; `latency` observes a live namespace and reports
//! per-hop and end-to-end latency; `ping` compares one iceoryx2 hop with a Unix socket.

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::time::Duration;
use touchplan_probe::clock::{ClockRun, run_cyclictest, run_timer};
use touchplan_probe::{latency, ping};
use touchplan_runtime::cli::CommonArgs;

#[global_allocator]
static ALLOC: touchplan_runtime::alloc::CyclicAlloc = touchplan_runtime::alloc::CyclicAlloc;

#[derive(Parser)]
#[command(version, about = "touchplan's measuring tools")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// The 1 kHz timer beside cyclictest, without and with SCHED_FIFO, same duration each.
    Clock {
        /// Seconds per run (four runs: timer and cyclictest, each without and with SCHED_FIFO).
        #[arg(long, default_value_t = 10.0)]
        duration: f64,
        /// Timer period in microseconds.
        #[arg(long, default_value_t = 1000)]
        period_us: u64,
        /// SCHED_FIFO priority of the real-time runs.
        #[arg(long, default_value_t = 80)]
        fifo_priority: u8,
        /// Skip the runs without SCHED_FIFO.
        #[arg(long)]
        fifo_only: bool,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Observe a live namespace (subscribers only) and report per-hop and end-to-end latency,
    /// topic rates, deadline misses and every stage's RSS. Runs until Ctrl-C without --duration.
    Latency {
        /// Seconds to observe; without it, until SIGINT/SIGTERM.
        #[arg(long)]
        duration: Option<f64>,
        /// Print JSON instead of a table (keys: tools/probe/README.md).
        #[arg(long)]
        json: bool,
        /// No 1 s progress lines on stderr.
        #[arg(long)]
        quiet: bool,
        /// Drain the subscribers every this many microseconds.
        #[arg(long, default_value_t = 500)]
        poll_us: u64,
        /// Seconds to wait for the namespace to come up.
        #[arg(long, default_value_t = 10.0)]
        wait: f64,
        /// SCHED_FIFO priority of the observer itself (keeps its queues drained under load).
        #[arg(long)]
        fifo: Option<u8>,
    },
    /// Round trip of one iceoryx2 hop (event-driven and busy-polling) beside Unix sockets, with
    /// the same payload, against a responder process started from this binary.
    Ping {
        /// Timed round trips per transport.
        #[arg(long, default_value_t = 10_000)]
        count: usize,
        /// Untimed round trips per transport first.
        #[arg(long, default_value_t = 1_000)]
        warmup: usize,
        /// Payload bytes per message (plus a 24-byte header), at most 65536.
        #[arg(long, default_value_t = 256)]
        payload: usize,
        /// SCHED_FIFO priority of both sides (needs root or CAP_SYS_NICE).
        #[arg(long)]
        fifo: Option<u8>,
        /// CPUs: `A,B` pins the initiator to A and the responder to B; `A` pins both to A.
        #[arg(long, value_parser = parse_cpus)]
        cpu: Option<(usize, usize)>,
        /// Print JSON instead of a table (keys: tools/probe/README.md).
        #[arg(long)]
        json: bool,
    },
    /// The other side of `ping` (started by it).
    #[command(hide = true)]
    PingResponder {
        #[arg(long)]
        payload: usize,
        #[arg(long)]
        fifo: Option<u8>,
        #[arg(long)]
        cpu: Option<usize>,
        #[arg(long)]
        skip_busy: bool,
    },
}

fn parse_cpus(s: &str) -> Result<(usize, usize), String> {
    let parse = |v: &str| {
        v.trim()
            .parse::<usize>()
            .map_err(|e| format!("CPU {v:?}: {e}"))
    };
    match s.split_once(',') {
        Some((a, b)) => Ok((parse(a)?, parse(b)?)),
        None => {
            let a = parse(s)?;
            Ok((a, a))
        }
    }
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    if matches!(args.command, Cmd::Latency { .. }) {
        // SIGINT/SIGTERM become data for the observer's wait (before anything else runs).
        touchplan_runtime::signals::block_termination_signals()
            .context("blocking termination signals")?;
    }
    args.common.init_logging("probe");
    match args.command {
        Cmd::Latency {
            duration,
            json,
            quiet,
            poll_us,
            wait,
            fifo,
        } => {
            let ns = args.common.namespace()?;
            let _rt = touchplan_runtime::rt::RtSettings {
                fifo_priority: fifo,
                ..Default::default()
            }
            .apply()
            .context("--fifo")?;
            let opts = latency::ObserveOptions {
                duration: duration.map(Duration::from_secs_f64),
                poll: Duration::from_micros(poll_us.max(50)),
                wait_for: Duration::from_secs_f64(wait),
                progress: !quiet,
            };
            let settings = touchplan_ipc::IoxSettings::from_env();
            let report = latency::observe(&ns, &settings, &opts)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                latency::print_table(&report);
            }
        }
        Cmd::Ping {
            count,
            warmup,
            payload,
            fifo,
            cpu,
            json,
        } => {
            let ns = args.common.namespace()?;
            let exe = std::env::current_exe().context("locating this binary")?;
            let opts = ping::PingOptions {
                count,
                warmup,
                payload,
                fifo,
                cpus: cpu,
            };
            let report = ping::run(&ns, &exe, &opts)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                ping::print_table(&report);
            }
        }
        Cmd::PingResponder {
            payload,
            fifo,
            cpu,
            skip_busy,
        } => {
            let ns = args.common.namespace()?;
            ping::respond(&ns, payload, fifo, cpu, skip_busy)?;
        }
        Cmd::Clock {
            duration,
            period_us,
            fifo_priority,
            fifo_only,
            json,
        } => {
            let d = Duration::from_secs_f64(duration);
            let p = Duration::from_micros(period_us);
            let mut runs: Vec<ClockRun> = Vec::new();
            let mut modes = vec![];
            if !fifo_only {
                modes.push(None);
            }
            modes.push(Some(fifo_priority));
            for fifo in modes {
                eprintln!("touchplan timer, {duration} s, fifo {fifo:?} ...");
                runs.push(run_timer(d, p, fifo).context("timer run")?);
                eprintln!("cyclictest, {duration} s, fifo {fifo:?} ...");
                runs.push(run_cyclictest(d, p, fifo).context("cyclictest run")?);
            }
            if json {
                println!("{}", serde_json::to_string_pretty(&runs)?);
            } else {
                print_table(&runs);
            }
        }
    }
    Ok(())
}

fn print_table(runs: &[ClockRun]) {
    println!(
        "{:<16} {:>5} | {:>9} {:>9} {:>9} {:>9} | {:>8} {:>8} {:>8} | {:>6} {:>9}",
        "tool",
        "fifo",
        "wake p50",
        "p99",
        "p99.9",
        "max",
        "per p50",
        "p99",
        "p99.9",
        "late",
        "rate Hz"
    );
    for r in runs {
        let per = r.period_us.unwrap_or_default();
        let dash = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1}"));
        println!(
            "{:<16} {:>5} | {:>9.1} {:>9.1} {:>9.1} {:>9.1} | {:>8} {:>8} {:>8} | {:>6} {:>9}",
            r.tool,
            r.fifo_priority.map_or("-".into(), |p| p.to_string()),
            r.wakeup_us.p50,
            r.wakeup_us.p99,
            r.wakeup_us.p999,
            r.wakeup_us.max,
            dash(r.period_us.map(|_| per.p50)),
            dash(r.period_us.map(|_| per.p99)),
            dash(r.period_us.map(|_| per.p999)),
            r.late_wakeups,
            dash(r.rate_hz),
        );
    }
    for pair in runs.chunks(2) {
        if let [t, c] = pair {
            println!(
                "fifo {:>4}: timer p99 / cyclictest p99 = {:.2}",
                t.fifo_priority.map_or("none".into(), |p| p.to_string()),
                t.wakeup_us.p99 / c.wakeup_us.p99.max(1.0)
            );
        }
    }
    println!(
        "(all times in us; 'late' = wake-ups more than one period after their expiry, plus overruns)"
    );
}
