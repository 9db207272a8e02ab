//! Beyond the paper: how far a controller leaves its line and how fast it is back, and the force
//! once the line is done (the combined nullspace + task-space controller relaxes the line where
//! the nullspace runs out).

use crate::run::{Run, Series};
use std::fmt::Write as _;

/// "Back on the line": closer than this to the commanded line (m).
pub const ON_LINE_M: f64 = 1e-3;
/// The force "at the end of the line" is the mean over this window after the line's end (s,
/// from the end of the goal's last segment): settled, and before any later event.
pub const LINE_END_WINDOW_S: (f64, f64) = (0.2, 0.4);

/// The path metrics of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct PathMetrics {
    /// The controller's label.
    pub label: String,
    /// When the goal's line ends (s since the goal; the sum of its durations), if known.
    pub line_end: Option<f64>,
    /// Mean |F| over [`LINE_END_WINDOW_S`] after the line's end (N).
    pub force_line_end: Option<f64>,
    /// Largest distance of the end effector from the line (m).
    pub max_deviation: f64,
    /// When the contact ended for good: the force falls below the threshold and stays below it
    /// to the end of the run (s); `None` if it never did or there was none.
    pub contact_end: Option<f64>,
    /// From `contact_end` until the end effector is within [`ON_LINE_M`] of the line for good
    /// (s); `None` without a contact end or if it is not back by the end of the run.
    pub back_on_line: Option<f64>,
}

fn distances(run: &Run) -> Series {
    let Some(goal) = run.goal.as_ref().filter(|g| !g.waypoints.is_empty()) else {
        return Series::default();
    };
    let i = run.ee.partition_point(|e| e.t <= goal.t);
    let start = run.ee[i.saturating_sub(1).min(run.ee.len().saturating_sub(1))].w_d;
    let mut line = vec![start];
    line.extend(goal.waypoints.iter().copied());
    Series {
        t: run.ee[i..].iter().map(|e| e.t).collect(),
        v: run.ee[i..]
            .iter()
            .map(|e| crate::metrics::polyline_distance(e.w, &line))
            .collect(),
    }
}

fn mean_between(s: &Series, a: f64, b: f64) -> Option<f64> {
    let v: Vec<f64> =
        s.t.iter()
            .zip(&s.v)
            .filter(|(t, _)| **t >= a && **t < b)
            .map(|(_, v)| *v)
            .collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// The first time after which `s` stays below `level` to its end, if it ends below it and
/// was at or above it after `from`.
fn below_for_good(s: &Series, level: f64, from: f64) -> Option<f64> {
    let start = s.t.partition_point(|&t| t < from);
    let last = (start..s.len()).rev().find(|&i| s.v[i] >= level)?;
    s.t.get(last + 1).copied()
}

impl PathMetrics {
    /// The path metrics of `run` with contact threshold `threshold` (N).
    pub fn of(run: &Run, threshold: f64) -> Self {
        let line_end = run
            .goal
            .as_ref()
            .filter(|g| !g.durations.is_empty() && g.durations.iter().all(|d| d.is_finite()))
            .map(|g| g.t + g.durations.iter().sum::<f64>());
        let force_line_end = line_end.and_then(|t| {
            mean_between(&run.force, t + LINE_END_WINDOW_S.0, t + LINE_END_WINDOW_S.1)
        });
        let d = distances(run);
        let max_deviation =
            d.v.iter()
                .copied()
                .filter(|v| v.is_finite())
                .fold(0.0, f64::max);
        let contact_end = below_for_good(&run.force, threshold, 0.0);
        let back_on_line =
            contact_end.and_then(|tc| below_for_good(&d, ON_LINE_M, tc).map(|t| (t - tc).max(0.0)));
        Self {
            label: run.label.clone(),
            line_end,
            force_line_end,
            max_deviation,
            contact_end,
            back_on_line,
        }
    }
}

/// The path table as markdown: one column per run, one row per metric (so that the report's
/// main table stays the only one with a row per controller).
pub fn path_table(metrics: &[PathMetrics]) -> String {
    let o = |v: Option<f64>, digits: usize| {
        v.map_or_else(|| "-".to_string(), |v| format!("{v:.digits$}"))
    };
    let mut s = String::from("| |");
    for m in metrics {
        let _ = write!(s, " {} |", m.label);
    }
    s.push_str("\n|---|");
    for _ in metrics {
        s.push_str("---:|");
    }
    s.push('\n');
    let mut row = |name: String, cell: &dyn Fn(&PathMetrics) -> String| {
        let _ = write!(s, "| {name} |");
        for m in metrics {
            let _ = write!(s, " {} |", cell(m));
        }
        s.push('\n');
    };
    row("force at end of line (N)".into(), &|m| {
        o(m.force_line_end, 2)
    });
    row("largest path deviation (mm)".into(), &|m| {
        format!("{:.1}", m.max_deviation * 1e3)
    });
    row("contact ends (s)".into(), &|m| o(m.contact_end, 2));
    row(
        format!("back within {:.0} mm after (s)", ON_LINE_M * 1e3),
        &|m| o(m.back_on_line, 3),
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::{EePoint, Goal};

    /// A run along the x axis from 0 to 1 m in 1 s, a 20 mm bulge in y from 1.2 s, decaying
    /// with e^(-10 (t - 2)) from 2 s; a force of 5 N from 0.5 s to 2.0 s.
    fn synthetic() -> Run {
        let dt = 1e-3;
        let n = 4000;
        let ee = (0..=n)
            .map(|i| {
                let t = f64::from(i) * dt;
                let x = t.min(1.0);
                let y = if t < 1.2 {
                    0.0
                } else if t < 2.0 {
                    0.02
                } else {
                    0.02 * (-10.0 * (t - 2.0)).exp()
                };
                EePoint {
                    t,
                    w: [x, y, 0.0],
                    w_d: [x, 0.0, 0.0],
                }
            })
            .collect();
        let force = Series::from_pairs(
            (0..=n)
                .map(|i| {
                    let t = f64::from(i) * dt;
                    (t, if (0.5..2.0).contains(&t) { 5.0 } else { 0.0 })
                })
                .collect(),
        );
        Run {
            label: "synthetic".into(),
            force,
            ee,
            goal: Some(Goal {
                t: 0.0,
                waypoints: vec![[1.0, 0.0, 0.0]],
                durations: vec![1.0],
            }),
            ..Default::default()
        }
    }

    #[test]
    fn deviation_contact_end_and_return_of_a_known_run() {
        let m = PathMetrics::of(&synthetic(), 2.0);
        assert!((m.max_deviation - 0.02).abs() < 1e-9, "{}", m.max_deviation);
        assert_eq!(m.line_end, Some(1.0));
        // 5 N over [1.2, 1.4) s after the line's end
        assert!((m.force_line_end.expect("window") - 5.0).abs() < 1e-12);
        let tc = m.contact_end.expect("contact ends");
        assert!((tc - 2.0).abs() < 2e-3, "{tc}");
        // 0.02 e^(-10 t) < 0.001: t = ln(20) / 10 = 0.2996 s
        let back = m.back_on_line.expect("back");
        assert!((back - 20f64.ln() / 10.0).abs() < 2e-3, "{back}");
        let table = path_table(&[m]);
        for line in [
            "| | synthetic |",
            "| force at end of line (N) | 5.00 |",
            "| largest path deviation (mm) | 20.0 |",
            "| contact ends (s) | 2.00 |",
            "| back within 1 mm after (s) | 0.30",
        ] {
            assert!(table.contains(line), "{line}:\n{table}");
        }
    }

    #[test]
    fn no_contact_end_no_return() {
        let mut r = synthetic();
        r.force = Series::from_pairs((0..=100).map(|i| (f64::from(i) * 0.04, 5.0)).collect());
        let m = PathMetrics::of(&r, 2.0);
        assert_eq!(m.contact_end, None);
        assert_eq!(m.back_on_line, None);
        r.goal = None;
        let m = PathMetrics::of(&r, 2.0);
        assert_eq!(
            (m.line_end, m.force_line_end, m.max_deviation),
            (None, None, 0.0)
        );
    }
}
