//! Beyond the paper: two contacts at once (Sec. IV-F, "one controller instance per robot
//! link"). Two bands touch two tactile modules (link 4 and link 6) while the arm follows the
//! experiment's line; each controller runs with one contact slot per module.
//!
//! The scene runs on the in-process lockstep loop ([`crate::lockstep`]): the tactile stage
//! binary handles one module per process (and `tactile/sample` has one publisher), so the
//! pipeline cannot run two modules yet; the loop steps the same stage libraries. Output: the
//! figure `fig_two_contacts` (both forces over time, per controller) and a section of
//! `report.md`.

use crate::config::{ConfigError, ControllerSpec, GoalFile};
use crate::lockstep::{LockstepError, Scene, Trace, run};
use serde::Deserialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use touchplan_report::Series;
use touchplan_report::plot::{Figure, PlotError};

/// `[two_contacts]` of the experiment file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TwoContactsConfig {
    /// The sim configuration with both bands and modules.
    pub sim_config: PathBuf,
    /// Simulated time after the goal (s).
    pub duration_s: f64,
    /// The controllers (planner configurations with two contact slots), in the report's order.
    pub controllers: Vec<ControllerSpec>,
}

/// Errors of the two-contact scene.
#[derive(Debug, thiserror::Error)]
pub enum TwoContactsError {
    /// A configuration is wrong.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The lockstep run failed.
    #[error("two-contact scene, {controller}: {source}")]
    Run {
        /// The controller.
        controller: String,
        /// Why.
        source: LockstepError,
    },
    /// The figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// A file could not be written.
    #[error("{path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// The numbers of one controller's run in the two-contact scene.
#[derive(Debug, Clone, PartialEq)]
pub struct TwoContactsMetrics {
    /// The controller.
    pub label: String,
    /// Largest |F_sen| per module (N): link 4, link 6.
    pub peak: [f64; 2],
    /// Mean |F_sen| over the last 0.2 s per module (N).
    pub end: [f64; 2],
    /// Time both modules are above the threshold at once (s).
    pub both_in_contact: f64,
    /// Largest distance of the tip from the line (m).
    pub max_deviation: f64,
}

impl TwoContactsMetrics {
    /// The metrics of a trace, contact threshold `threshold` (N).
    pub fn of(label: &str, tr: &Trace, threshold: f64) -> Self {
        let mut peak = [0.0f64; 2];
        let mut both = 0.0;
        let t_end = tr.samples.last().map_or(0.0, |s| s.t);
        let mut end = [0.0; 2];
        let mut n_end = 0usize;
        for s in &tr.samples {
            for (p, f) in peak.iter_mut().zip(&s.force) {
                *p = p.max(*f);
            }
            if s.force[0] > threshold && s.force[1] > threshold {
                both += 1e-3;
            }
            if s.t >= t_end - 0.2 {
                end[0] += s.force[0];
                end[1] += s.force[1];
                n_end += 1;
            }
        }
        let n = n_end.max(1) as f64;
        Self {
            label: label.to_string(),
            peak,
            end: [end[0] / n, end[1] / n],
            both_in_contact: both,
            max_deviation: tr
                .samples
                .iter()
                .map(|s| s.line_deviation)
                .fold(0.0, f64::max),
        }
    }
}

/// What the scene produced.
#[derive(Debug, Clone)]
pub struct TwoContactsOutcome {
    /// Per controller.
    pub metrics: Vec<TwoContactsMetrics>,
    /// The markdown section (also appended to report.md).
    pub markdown: String,
}

/// The table: one column per controller (the report's main table is the one with a row per
/// controller).
pub fn table(metrics: &[TwoContactsMetrics], threshold: f64) -> String {
    let mut s = String::from("| |");
    for m in metrics {
        let _ = write!(s, " {} |", m.label);
    }
    s.push_str("\n|---|");
    for _ in metrics {
        s.push_str("---:|");
    }
    s.push('\n');
    let mut row = |name: &str, cell: &dyn Fn(&TwoContactsMetrics) -> String| {
        let _ = write!(s, "| {name} |");
        for m in metrics {
            let _ = write!(s, " {} |", cell(m));
        }
        s.push('\n');
    };
    row("peak force link 4 (N)", &|m| format!("{:.2}", m.peak[0]));
    row("peak force link 6 (N)", &|m| format!("{:.2}", m.peak[1]));
    row("force at end link 4 (N)", &|m| format!("{:.2}", m.end[0]));
    row("force at end link 6 (N)", &|m| format!("{:.2}", m.end[1]));
    let both = format!("both above {threshold} N (s)");
    row(&both, &|m| format!("{:.2}", m.both_in_contact));
    row("max path deviation (mm)", &|m| {
        format!("{:.1}", m.max_deviation * 1e3)
    });
    s
}

/// Runs the scene for every controller (paths relative to `workdir`) and writes
/// `fig_two_contacts.png/.svg` into `out`; returns the metrics and the markdown section.
pub fn run_two_contacts(
    cfg: &TwoContactsConfig,
    goal: &Path,
    workdir: &Path,
    out: &Path,
    threshold: f64,
) -> Result<TwoContactsOutcome, TwoContactsError> {
    let _ = GoalFile::load(&workdir.join(goal))?;
    let mut traces = Vec::new();
    for c in &cfg.controllers {
        let err = |source| TwoContactsError::Run {
            controller: c.name.clone(),
            source,
        };
        let scene = Scene::load(
            workdir,
            &cfg.sim_config,
            &c.planner_config,
            goal,
            cfg.duration_s,
        )
        .map_err(err)?;
        traces.push((c.name.clone(), run(&scene).map_err(err)?));
    }
    let series: Vec<(String, Series)> = traces
        .iter()
        .flat_map(|(name, tr)| {
            (0..2).map(move |m| {
                let link = if m == 0 { "link 4" } else { "link 6" };
                (
                    format!("{name}, {link}"),
                    Series {
                        t: tr.samples.iter().map(|s| s.t).collect(),
                        v: tr.samples.iter().map(|s| s.force[m]).collect(),
                    },
                )
            })
        })
        .collect();
    Figure {
        title: "Two contacts at once: force on the modules of link 4 and link 6 (|F_sen|)",
        x_label: "time since the goal (s)",
        y_label: "|F| (N)",
        curves: series.iter().map(|(l, s)| (l.as_str(), s)).collect(),
        level: Some((threshold, format!("threshold {threshold} N"))),
    }
    .write(out, "fig_two_contacts")?;
    let metrics: Vec<TwoContactsMetrics> = traces
        .iter()
        .map(|(name, tr)| TwoContactsMetrics::of(name, tr, threshold))
        .collect();
    let mut md = String::new();
    let _ = writeln!(
        md,
        "## Beyond the paper: two contacts at once (Sec. IV-F)\n\n\
         Two bands touch the tactile modules on link 4 and on link 6 (`{}`), one controller \
         instance per contact. Run on the in-process lockstep loop (the stage libraries in one \
         process, virtual time: the tactile stage binary handles one module per process), \
         {} s after the goal.\n\n{}\n![two contacts](fig_two_contacts.png)\n",
        cfg.sim_config.display(),
        cfg.duration_s,
        table(&metrics, threshold)
    );
    Ok(TwoContactsOutcome {
        metrics,
        markdown: md,
    })
}
