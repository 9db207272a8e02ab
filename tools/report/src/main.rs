//! `touchplan-report`: Fig. 6, Fig. 7 and the table from recordings.
//!
//! ```text
//! touchplan-report --out DIR [--threshold 2] baseline=b.mcap gradient=g.mcap feedback=f.mcap
//! ```
#![forbid(unsafe_code)]

use anyhow::{Context, bail};
use clap::Parser;
use std::path::PathBuf;
use touchplan_report::{DEFAULT_THRESHOLD_N, load_run, write_report_with};

#[derive(Parser)]
#[command(
    version,
    about = "The paper's Fig. 6, Fig. 7 and table from touchplan recordings"
)]
struct Args {
    /// Directory for fig6.png/.svg, fig7.png/.svg and report.md.
    #[arg(long)]
    out: PathBuf,
    /// Contact threshold of "time above" and "first contact" (N).
    #[arg(long, default_value_t = DEFAULT_THRESHOLD_N)]
    threshold: f64,
    /// Recordings as LABEL=FILE.mcap (a bare FILE is labelled by its file stem).
    #[arg(required = true)]
    runs: Vec<String>,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    if !(args.threshold.is_finite() && args.threshold >= 0.0) {
        bail!(
            "--threshold {}: must be a finite value >= 0",
            args.threshold
        );
    }
    let mut runs = Vec::new();
    for spec in &args.runs {
        let (label, path) = match spec.split_once('=') {
            Some((l, p)) => (l.to_string(), PathBuf::from(p)),
            None => {
                let p = PathBuf::from(spec);
                let l = p
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_else(|| spec.clone());
                (l, p)
            }
        };
        runs.push(load_run(&path, &label).with_context(|| format!("loading {spec}"))?);
    }
    let report = write_report_with(&runs, &args.out, args.threshold)
        .with_context(|| format!("writing the report into {}", args.out.display()))?;
    print!("{}", report.table);
    for f in &report.files {
        eprintln!("wrote {}", f.display());
    }
    Ok(())
}
