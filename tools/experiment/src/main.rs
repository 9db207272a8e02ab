//! `touchplan-experiment`: the paper's experiments, recorded and reported.
//!
//! ```text
//! touchplan-experiment elastic-band --out DIR [--controllers baseline,gradient,feedback]
//!     [--experiment config/experiments/elastic_band.toml] [--duration S]
//!     [--clock real-time|lockstep] [--allow-invalid]
//! ```
//!
//! Exit status 3: a real-time run was not valid (report.md's "Run validity": deadline misses,
//! lost samples or stale tactile cycles past their limits), unless `--allow-invalid`.
//!
//! Without `--experiment` it runs the configuration directory's experiment
//! ([`touchplan_runtime::cli::config_dir`]: `TOUCHPLAN_CONFIG_DIR`, `./config`, or beside the
//! executable), so it works from any directory.

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use touchplan_experiment::{Options, run};
use touchplan_runtime::cli::{self, CommonArgs};
use touchplan_runtime::signals;

#[derive(Parser)]
#[command(version, about = "touchplan's experiments (Schuetz et al., Sec. V)")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// The elastic-band experiment: one run per controller, recordings, Fig. 6, Fig. 7, table.
    ElasticBand {
        /// Output directory (recordings, launch files, logs, figures, report.md).
        #[arg(long)]
        out: PathBuf,
        /// Controllers to run, comma separated (default: all of the experiment file).
        #[arg(long, value_delimiter = ',')]
        controllers: Vec<String>,
        /// The experiment file [default: config/experiments/elastic_band.toml under the
        /// configuration directory, see TOUCHPLAN_CONFIG_DIR; the pipeline then runs there]. The
        /// paths inside a given file are relative to the current directory.
        #[arg(long)]
        experiment: Option<PathBuf>,
        /// Recording time after the goal (s), instead of the file's duration_s.
        #[arg(long)]
        duration: Option<f64>,
        /// Log level of the pipeline's processes (their output goes to DIR/<controller>/touchplan.log).
        #[arg(long, default_value = "info")]
        pipeline_log: String,
        /// No progress lines.
        #[arg(long)]
        quiet: bool,
        /// Skip the experiment file's two-contact scene (run in process after the pipeline runs).
        #[arg(long)]
        no_two_contacts: bool,
        /// real-time: the stage processes at 1 kHz (the runtime's timing is part of the result);
        /// lockstep: the stages' own cycle steps in this process, one virtual millisecond after
        /// the other, as fast as they compute (the same numbers on any host).
        #[arg(long, value_enum, default_value_t = touchplan_experiment::clock::Clock::RealTime)]
        clock: touchplan_experiment::clock::Clock,
        /// Exit 0 even when a real-time run was not valid (too many deadline misses, lost
        /// samples or stale tactile cycles: report.md's "Run validity").
        #[arg(long)]
        allow_invalid: bool,
    },
}

fn main() -> anyhow::Result<()> {
    signals::block_termination_signals().context("blocking SIGTERM/SIGINT")?;
    let args = Args::parse();
    args.common.init_logging("experiment");
    let Cmd::ElasticBand {
        out,
        controllers,
        experiment,
        duration,
        pipeline_log,
        quiet,
        no_two_contacts,
        clock,
        allow_invalid,
    } = args.command;
    let cancel = Arc::new(AtomicBool::new(false));
    let sigfd = signals::termination_signalfd().context("signalfd")?;
    {
        let cancel = cancel.clone();
        std::thread::spawn(move || {
            loop {
                if let Some(sig) = signals::read_signal(&sigfd) {
                    eprintln!("signal {sig}: stopping the experiment");
                    cancel.store(true, Ordering::Relaxed);
                    return;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
        });
    }
    // The default experiment is the configuration directory's; its paths (and the pipeline's)
    // are relative to the directory above it. A given one's are relative to this directory.
    let (experiment, workdir) = match experiment {
        Some(p) => (p, PathBuf::from(".")),
        None => (
            cli::default_config("config/experiments/elastic_band.toml"),
            cli::config_base(),
        ),
    };
    let mut opts = Options::new(&experiment, &out);
    opts.workdir = workdir;
    opts.controllers = controllers;
    opts.duration_s = duration;
    opts.progress = !quiet;
    opts.pipeline_log = pipeline_log;
    opts.cancel = cancel;
    opts.two_contacts = !no_two_contacts;
    opts.clock = clock;
    let t0 = Instant::now();
    let outcome = run(&opts)
        .with_context(|| format!("elastic-band experiment ({})", experiment.display()))?;
    // A reader that went away (`| head`) is no failure of the experiment.
    {
        use std::io::Write;
        let mut stdout = std::io::stdout().lock();
        if let Err(e) = write!(stdout, "{}", outcome.report.table).and_then(|()| stdout.flush())
            && e.kind() != std::io::ErrorKind::BrokenPipe
        {
            return Err(e).context("writing the table");
        }
        if let Some(t) = &outcome.two_contacts
            && let Err(e) = write!(stdout, "\n{}", t.markdown).and_then(|()| stdout.flush())
            && e.kind() != std::io::ErrorKind::BrokenPipe
        {
            return Err(e).context("writing the two-contact table");
        }
    }
    for r in &outcome.runs {
        eprintln!(
            "{}: {:.1} s, {} messages, {} lost, {}",
            r.controller,
            r.elapsed.as_secs_f64(),
            r.summary.total_written(),
            r.summary.total_lost(),
            r.mcap.display()
        );
    }
    eprintln!(
        "report: {} ({:.1} s in all)",
        out.join("report.md").display(),
        t0.elapsed().as_secs_f64()
    );
    let reasons: Vec<String> = outcome.validity.iter().flat_map(|v| v.reasons()).collect();
    if reasons.is_empty() {
        if !outcome.validity.is_empty() {
            eprintln!("every run valid (report.md: Run validity)");
        }
        return Ok(());
    }
    eprintln!(
        "NOT VALID: the host could not keep up, the numbers are not the controllers' alone          (--clock lockstep gives numbers that do not depend on the host):\n  {}",
        reasons.join("\n  ")
    );
    if allow_invalid {
        return Ok(());
    }
    std::process::exit(3)
}
