//! The report: figures, the table as markdown, `report.md`.

use crate::metrics::{DeviationReference, Metrics, RELEASE_LEVEL_N};
use crate::plot::{PlotError, fig6, fig7};
use crate::run::Run;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The paper's contact threshold F_th (N), the default of the table's "time above".
pub const DEFAULT_THRESHOLD_N: f64 = 2.0;

/// Errors writing a report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// A file could not be written.
    #[error("writing {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Nothing to report.
    #[error("no runs to report")]
    NoRuns,
    /// Recordings without the samples the figures and the table are made of.
    #[error("nothing to report from {}", .0.join("; "))]
    Empty(Vec<String>),
}

/// What [`write_report`] produced.
#[derive(Debug, Clone)]
pub struct Report {
    /// One row per run.
    pub metrics: Vec<Metrics>,
    /// The markdown table.
    pub table: String,
    /// The files written.
    pub files: Vec<PathBuf>,
}

fn f(v: f64, digits: usize) -> String {
    format!("{v:.digits$}")
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "-".to_string(), |v| f(v, digits))
}

/// The table as markdown: one row per controller.
pub fn markdown_table(metrics: &[Metrics]) -> String {
    let th = metrics.first().map_or(DEFAULT_THRESHOLD_N, |m| m.threshold);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| controller | peak force (N) | time above {th} N (s) | force at end (N) | contact to < {RELEASE_LEVEL_N} N (s) | max path deviation (m) | peak joint speed (rad/s) | peak q_dot^T q_dot |"
    );
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|---:|---:|");
    for m in metrics {
        let dev = match m.deviation_reference {
            DeviationReference::None => "-".to_string(),
            _ => format!("{:.4}", m.max_deviation),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            m.label,
            f(m.peak_force, 2),
            f(m.time_above, 2),
            f(m.force_end, 2),
            opt(m.release_time, 2),
            dev,
            f(m.peak_joint_speed, 3),
            f(m.peak_q_dot_sq, 3),
        );
    }
    s
}

/// Writes fig6.png/.svg, fig7.png/.svg and report.md into `dir` with the paper's threshold.
/// Fails with [`ReportError::Empty`] (before writing anything) when a run has no force or no
/// joint velocity samples ([`Run::missing`]).
pub fn write_report(runs: &[Run], dir: &Path) -> Result<Report, ReportError> {
    write_report_with(runs, dir, DEFAULT_THRESHOLD_N)
}

/// [`write_report`] with the contact threshold `threshold` (N).
pub fn write_report_with(runs: &[Run], dir: &Path, threshold: f64) -> Result<Report, ReportError> {
    if runs.is_empty() {
        return Err(ReportError::NoRuns);
    }
    // An empty recording would give zeros and blank figures that look like a result.
    let empty: Vec<String> = runs
        .iter()
        .filter_map(|r| {
            let m = r.missing();
            (!m.is_empty()).then(|| format!("{} ({}): {}", r.label, r.path.display(), m.join(", ")))
        })
        .collect();
    if !empty.is_empty() {
        return Err(ReportError::Empty(empty));
    }
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Write {
        path: dir.to_path_buf(),
        source,
    })?;
    fig6(runs, threshold, dir)?;
    fig7(runs, dir)?;
    let metrics: Vec<Metrics> = runs.iter().map(|r| Metrics::of(r, threshold)).collect();
    let table = markdown_table(&metrics);
    let mut md = String::new();
    let _ = writeln!(md, "# Elastic-band experiment (Schuetz et al., Sec. V)\n");
    let _ = writeln!(md, "{table}");
    let _ = writeln!(
        md,
        "Force: |F_sen| of the tactile module as the module estimates it (`tactile/sample` \
         field `force`, eq. (3)), samples without a reading left out. Times are seconds since the \
         task goal was published. *time above*: time with the force above {threshold} N. *force \
         at end*: mean over the last 0.2 s. *contact to < {RELEASE_LEVEL_N} N*: from the first \
         force above {threshold} N until the force falls below {RELEASE_LEVEL_N} N for good (0: \
         it never reached {RELEASE_LEVEL_N} N; -: still above at the end, or no contact). *max \
         path deviation*: largest distance of the end effector w (`planner/status`) from the \
         commanded straight line (from w_d when the goal arrived through the goal's way-points). \
         *peak joint speed*: max |q_dot_i| of the measured joint velocities \
         (`ethercat/joint_state`; m/s for the lift).\n"
    );
    let paths: Vec<crate::relax::PathMetrics> = runs
        .iter()
        .map(|r| crate::relax::PathMetrics::of(r, threshold))
        .collect();
    let _ = writeln!(
        md,
        "## Beyond the paper: the path (the combined controller relaxes it)\n\n{}\n*force at end of line*: mean force {:.1}-{:.1} s after the goal's \
         line ends (its durations summed). *largest path deviation*: as above, in mm. *contact \
         ends*: the force falls below {threshold} N for good (-: it does not). *back within \
         {:.0} mm after*: from then until the end effector stays within {:.0} mm of the line.\n",
        crate::relax::path_table(&paths),
        crate::relax::LINE_END_WINDOW_S.0,
        crate::relax::LINE_END_WINDOW_S.1,
        crate::relax::ON_LINE_M * 1e3,
        crate::relax::ON_LINE_M * 1e3,
    );
    let _ = writeln!(
        md,
        "![Fig. 6](fig6.png)\n\n*Fig. 6: resulting force on the tactile module over time per \
         controller (`tactile/sample` force magnitude, N); dashed: the {threshold} N threshold.*\n"
    );
    let _ = writeln!(
        md,
        "![Fig. 7](fig7.png)\n\n*Fig. 7: squared joint velocities q_dot^T q_dot over time, one \
         panel per controller on a shared time axis, each panel scaled to its own curve (mind the \
         y axes: the peaks are in the table), from the measured joint velocities \
         (`ethercat/joint_state`).*\n"
    );
    let _ = writeln!(md, "Recordings:\n");
    for r in runs {
        let _ = writeln!(md, "- {}: `{}`", r.label, r.path.display());
    }
    let path = dir.join("report.md");
    std::fs::write(&path, md).map_err(|source| ReportError::Write {
        path: path.clone(),
        source,
    })?;
    let files = ["fig6.png", "fig6.svg", "fig7.png", "fig7.svg", "report.md"]
        .iter()
        .map(|n| dir.join(n))
        .collect();
    Ok(Report {
        metrics,
        table,
        files,
    })
}
