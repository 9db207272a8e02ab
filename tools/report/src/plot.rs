//! The figures, as PNG (with the embedded DejaVu Sans, no system font library) and SVG.

use crate::run::{Run, Series};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// DejaVu Sans (Bitstream Vera license, `assets/LICENSE-DejaVu.txt`).
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Errors drawing a figure.
#[derive(Debug, thiserror::Error)]
#[error("drawing {path}: {reason}")]
pub struct PlotError {
    /// The file.
    pub path: String,
    /// plotters' error.
    pub reason: String,
}

fn register_font() -> Result<(), String> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
            .map_err(|_| "the embedded font is not a valid TTF".to_string())
    })
    .clone()
}

/// One figure: a title, axis labels, one curve per run, an optional horizontal level.
#[derive(Debug, Clone)]
pub struct Figure<'a> {
    /// Title (the caption's first line).
    pub title: &'a str,
    /// x-axis label.
    pub x_label: &'a str,
    /// y-axis label.
    pub y_label: &'a str,
    /// (label, series) per curve.
    pub curves: Vec<(&'a str, &'a Series)>,
    /// A dashed horizontal line (value, label).
    pub level: Option<(f64, String)>,
}

const SIZE: (u32, u32) = (1000, 600);
const MAX_POINTS: usize = 2000;

/// The curve colors (baseline, gradient, feedback, ...).
const COLORS: [RGBColor; 6] = [
    RGBColor(200, 30, 30),
    RGBColor(30, 90, 200),
    RGBColor(20, 150, 60),
    RGBColor(150, 60, 170),
    RGBColor(230, 140, 0),
    RGBColor(80, 80, 80),
];

impl Figure<'_> {
    /// Writes `<stem>.png` and `<stem>.svg` into `dir`.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<(), PlotError> {
        let png = dir.join(format!("{stem}.png"));
        let svg = dir.join(format!("{stem}.svg"));
        let err = |p: &Path| {
            let p = p.display().to_string();
            move |reason: String| PlotError {
                path: p.clone(),
                reason,
            }
        };
        register_font().map_err(err(&png))?;
        {
            let root = BitMapBackend::new(&png, SIZE).into_drawing_area();
            self.draw(&root).map_err(err(&png))?;
            root.present().map_err(|e| err(&png)(e.to_string()))?;
        }
        {
            let root = SVGBackend::new(&svg, SIZE).into_drawing_area();
            self.draw(&root).map_err(err(&svg))?;
            root.present().map_err(|e| err(&svg)(e.to_string()))?;
        }
        Ok(())
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
        root.fill(&WHITE).map_err(e)?;
        let (mut x0, mut x1, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
        for (_, s) in &self.curves {
            for (&t, &v) in s.t.iter().zip(&s.v) {
                if t.is_finite() && v.is_finite() {
                    x0 = x0.min(t);
                    x1 = x1.max(t);
                    y1 = y1.max(v);
                }
            }
        }
        if let Some((l, _)) = &self.level {
            y1 = y1.max(*l);
        }
        if !(x0.is_finite() && x1 > x0) {
            (x0, x1) = (0.0, 1.0);
        }
        let y1 = if y1 > 0.0 { y1 * 1.08 } else { 1.0 };
        let mut chart = ChartBuilder::on(root)
            .caption(self.title, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, 0.0..y1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(self.x_label)
            .y_desc(self.y_label)
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(e)?;
        for (i, (label, s)) in self.curves.iter().enumerate() {
            let color = COLORS[i % COLORS.len()];
            chart
                .draw_series(LineSeries::new(
                    decimate(s, MAX_POINTS),
                    color.stroke_width(2),
                ))
                .map_err(e)?
                .label(*label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
        }
        if let Some((level, label)) = &self.level {
            let style = RGBColor(110, 110, 110).stroke_width(1);
            chart
                .draw_series(
                    dashed(x0, x1, *level, 60)
                        .into_iter()
                        .map(|seg| PathElement::new(seg, style)),
                )
                .map_err(e)?;
            chart
                .draw_series(std::iter::once(Text::new(
                    label.clone(),
                    (x0 + 0.01 * (x1 - x0), *level + 0.015 * y1),
                    ("sans-serif", 14).into_font().color(&RGBColor(90, 90, 90)),
                )))
                .map_err(e)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 16))
            .draw()
            .map_err(e)?;
        Ok(())
    }
}

fn dashed(x0: f64, x1: f64, y: f64, n: usize) -> Vec<Vec<(f64, f64)>> {
    let step = (x1 - x0) / n as f64;
    (0..n)
        .step_by(2)
        .map(|i| {
            let a = x0 + i as f64 * step;
            vec![(a, y), ((a + step).min(x1), y)]
        })
        .collect()
}

/// At most about `max` points: the minimum and maximum of each bin, in time order, so that
/// peaks survive.
pub fn decimate(s: &Series, max: usize) -> Vec<(f64, f64)> {
    let pts: Vec<(f64, f64)> =
        s.t.iter()
            .zip(&s.v)
            .map(|(&t, &v)| (t, v))
            .filter(|(t, v)| t.is_finite() && v.is_finite())
            .collect();
    let bins = (max / 2).max(1);
    if pts.len() <= max {
        return pts;
    }
    let per = pts.len().div_ceil(bins);
    let mut out = Vec::with_capacity(2 * bins);
    for chunk in pts.chunks(per) {
        let (mut lo, mut hi) = (0, 0);
        for (i, p) in chunk.iter().enumerate() {
            if p.1 < chunk[lo].1 {
                lo = i;
            }
            if p.1 > chunk[hi].1 {
                hi = i;
            }
        }
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push(chunk[a]);
        if b != a {
            out.push(chunk[b]);
        }
    }
    out
}

/// Fig. 6 of the paper: the force on the tactile module over time, one curve per run.
pub fn fig6(runs: &[Run], threshold: f64, dir: &Path) -> Result<(), PlotError> {
    Figure {
        title: "Fig. 6: force on the tactile module |F_sen| (tactile/sample force, eq. (3))",
        x_label: "time since the goal (s)",
        y_label: "|F| (N)",
        curves: runs.iter().map(|r| (r.label.as_str(), &r.force)).collect(),
        level: Some((threshold, format!("threshold {threshold} N"))),
    }
    .write(dir, "fig6")
}

/// Fig. 7 of the paper: q_dot^T q_dot over time, one curve per run.
pub fn fig7(runs: &[Run], dir: &Path) -> Result<(), PlotError> {
    Figure {
        title: "Fig. 7: squared joint velocities q_dot^T q_dot (ethercat/joint_state velocity)",
        x_label: "time since the goal (s)",
        y_label: "q_dot^T q_dot",
        curves: runs
            .iter()
            .map(|r| (r.label.as_str(), &r.q_dot_sq))
            .collect(),
        level: None,
    }
    .write(dir, "fig7")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_peaks_and_bounds_the_size() {
        let s = Series::from_pairs(
            (0..100_000)
                .map(|i| (i as f64 * 1e-3, if i == 54_321 { 99.0 } else { 1.0 }))
                .collect(),
        );
        let d = decimate(&s, 2000);
        assert!(d.len() <= 2000, "{}", d.len());
        assert!(d.iter().any(|p| p.1 == 99.0));
        assert!(d.windows(2).all(|w| w[0].0 <= w[1].0));
        let small = Series::from_pairs(vec![(0.0, 1.0), (1.0, 2.0)]);
        assert_eq!(decimate(&small, 2000).len(), 2);
    }
}
