//! `touchplan-probe`: measuring tools. `touchplan-probe clock` runs the 1 kHz timer beside
//! cyclictest, with and without SCHED_FIFO.

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::time::Duration;
use touchplan_ipc::cli::CommonArgs;
use touchplan_probe::clock::{ClockRun, run_cyclictest, run_timer};

#[global_allocator]
static ALLOC: touchplan_ipc::alloc::CyclicAlloc = touchplan_ipc::alloc::CyclicAlloc;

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
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    args.common.init_logging("probe");
    match args.command {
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
