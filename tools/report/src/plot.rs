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

/// A figure that draws itself on any plotters backend.
trait Draw {
    /// Pixel size of the PNG (and the SVG's view box).
    fn size(&self) -> (u32, u32);
    /// Draws onto `root`.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Writes `<stem>.png` and `<stem>.svg` of `fig` into `dir`.
fn write_figure(fig: &impl Draw, dir: &Path, stem: &str) -> Result<(), PlotError> {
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
        let root = BitMapBackend::new(&png, fig.size()).into_drawing_area();
        fig.draw(&root).map_err(err(&png))?;
        root.present().map_err(|e| err(&png)(e.to_string()))?;
    }
    {
        let root = SVGBackend::new(&svg, fig.size()).into_drawing_area();
        fig.draw(&root).map_err(err(&svg))?;
        root.present().map_err(|e| err(&svg)(e.to_string()))?;
    }
    Ok(())
}

impl Figure<'_> {
    /// Writes `<stem>.png` and `<stem>.svg` into `dir`.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<(), PlotError> {
        write_figure(self, dir, stem)
    }
}

impl Draw for Figure<'_> {
    fn size(&self) -> (u32, u32) {
        SIZE
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
        root.fill(&WHITE).map_err(e)?;
        let (x0, x1) = time_range(self.curves.iter().map(|c| c.1));
        let mut y1 = self
            .curves
            .iter()
            .map(|c| finite_max(c.1))
            .fold(0.0f64, f64::max);
        if let Some((l, _)) = &self.level {
            y1 = y1.max(*l);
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

/// A stack of panels, one curve each, sharing the time axis; each panel's y axis is scaled to
/// its own curve ([`panel_axes`]), so that a curve 65 times higher than another does not flatten
/// it onto the axis. Each panel names its curve and its peak.
#[derive(Debug, Clone)]
pub struct Panels<'a> {
    /// Title (the caption's first line).
    pub title: &'a str,
    /// x-axis label (under the last panel).
    pub x_label: &'a str,
    /// y-axis label (every panel).
    pub y_label: &'a str,
    /// (label, series), one panel each, top to bottom.
    pub curves: Vec<(&'a str, &'a Series)>,
}

/// Height of one panel (px).
const PANEL_HEIGHT: u32 = 210;

impl Panels<'_> {
    /// Writes `<stem>.png` and `<stem>.svg` into `dir`.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<(), PlotError> {
        write_figure(self, dir, stem)
    }
}

impl Draw for Panels<'_> {
    fn size(&self) -> (u32, u32) {
        let n = self.curves.len().max(1) as u32;
        (SIZE.0, (50 + 25 + PANEL_HEIGHT * n).max(SIZE.1))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
        root.fill(&WHITE).map_err(e)?;
        let body = root.titled(self.title, ("sans-serif", 22)).map_err(e)?;
        let axes = panel_axes(&self.curves.iter().map(|c| c.1).collect::<Vec<_>>());
        let (x0, x1) = axes.x;
        let n = self.curves.len().max(1);
        // The last panel is taller by the x-axis description.
        let (_, h) = body.dim_in_pixel();
        let desc = 25i32;
        let each = (h as i32 - desc) / n as i32;
        let mut rest = body;
        for (i, ((label, series), y1)) in self.curves.iter().zip(&axes.y_max).enumerate() {
            let last = i + 1 == n;
            let (panel, below) = if last {
                (rest.clone(), None)
            } else {
                let (a, b) = rest.split_vertically(each);
                (a, Some(b))
            };
            let color = COLORS[i % COLORS.len()];
            let mut chart = ChartBuilder::on(&panel)
                .margin_left(15)
                .margin_right(25)
                .margin_top(8)
                .x_label_area_size(if last { 30 + desc } else { 30 })
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, 0.0..*y1)
                .map_err(e)?;
            let mut mesh = chart.configure_mesh();
            mesh.y_desc(self.y_label)
                .y_labels(5)
                .label_style(("sans-serif", 14))
                .axis_desc_style(("sans-serif", 15))
                .light_line_style(RGBColor(235, 235, 235));
            if last {
                mesh.x_desc(self.x_label);
            }
            mesh.draw().map_err(e)?;
            let peak = finite_max(series);
            chart
                .draw_series(LineSeries::new(
                    decimate(series, MAX_POINTS),
                    color.stroke_width(2),
                ))
                .map_err(e)?
                .label(format!("{label} (peak {peak:.3})"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 16))
                .draw()
                .map_err(e)?;
            match below {
                Some(b) => rest = b,
                None => break,
            }
        }
        Ok(())
    }
}

/// The axes of a stack of panels: one time range for all, and per curve the top of its y
/// axis (from 0).
#[derive(Debug, Clone, PartialEq)]
pub struct PanelAxes {
    /// Time range (s), shared: the span of every curve's finite samples.
    pub x: (f64, f64),
    /// Per curve, in order: [`nice_ceil`] of 1.05 x its largest finite value (1 without one).
    pub y_max: Vec<f64>,
}

/// [`PanelAxes`] of `curves`.
pub fn panel_axes(curves: &[&Series]) -> PanelAxes {
    PanelAxes {
        x: time_range(curves.iter().copied()),
        y_max: curves
            .iter()
            .map(|s| nice_ceil(finite_max(s) * 1.05))
            .collect(),
    }
}

/// The smallest "round" number >= `v` among 1, 1.2, 1.5, 2, 2.5, 3, 4, 5, 6, 8 times a power of
/// ten (tick labels stay short); 1 for a `v` that is not positive and finite.
pub fn nice_ceil(v: f64) -> f64 {
    if !(v.is_finite() && v > 0.0) {
        return 1.0;
    }
    const STEPS: [f64; 11] = [1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0];
    let p = 10f64.powf(v.log10().floor());
    let m = v / p;
    // 1e-9: a v that is already round (2.5 = 2.5 x 10^0) stays itself despite rounding.
    STEPS
        .iter()
        .find(|&&s| s >= m * (1.0 - 1e-9))
        .map_or(10.0 * p, |s| s * p)
}

/// The span of the finite samples' times of `curves`; (0, 1) without a span.
fn time_range<'a>(curves: impl Iterator<Item = &'a Series>) -> (f64, f64) {
    let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
    for s in curves {
        for (&t, &v) in s.t.iter().zip(&s.v) {
            if t.is_finite() && v.is_finite() {
                x0 = x0.min(t);
                x1 = x1.max(t);
            }
        }
    }
    if x0.is_finite() && x1 > x0 {
        (x0, x1)
    } else {
        (0.0, 1.0)
    }
}

/// The largest finite value of a series with a finite time (0 without one).
fn finite_max(s: &Series) -> f64 {
    s.t.iter()
        .zip(&s.v)
        .filter(|(t, v)| t.is_finite() && v.is_finite())
        .map(|(_, &v)| v)
        .fold(0.0, f64::max)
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

/// Fig. 7 of the paper: q_dot^T q_dot over time, one panel per run on a shared time axis,
/// each panel scaled to its own run (the feedback controller's peaks are tens of times the
/// others': on one axis they would flatten the other curves).
pub fn fig7(runs: &[Run], dir: &Path) -> Result<(), PlotError> {
    Panels {
        title: "Fig. 7: squared joint velocities q_dot^T q_dot (ethercat/joint_state velocity; \
                each panel its own scale)",
        x_label: "time since the goal (s)",
        y_label: "q_dot^T q_dot",
        curves: runs
            .iter()
            .map(|r| (r.label.as_str(), &r.q_dot_sq))
            .collect(),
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

    #[test]
    fn nice_ceilings_are_round_and_just_above() {
        for (v, want) in [
            (0.117 * 1.05, 0.15),
            (0.259 * 1.05, 0.3),
            (7.641 * 1.05, 10.0),
            (7.6, 8.0),
            (2.5, 2.5),
            (1.0, 1.0),
            (1.0001, 1.2),
            (0.00093, 0.001),
            (1234.0, 1500.0),
            (9.5, 10.0),
        ] {
            let got = nice_ceil(v);
            assert!(
                (got - want).abs() < 1e-9 * want,
                "nice_ceil({v}) = {got}, want {want}"
            );
        }
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert_eq!(nice_ceil(bad), 1.0, "{bad}");
        }
        // Never below, never more than a third above (the widest steps: 1.5 -> 2, 3 -> 4, 6 -> 8).
        let mut v = 1e-4;
        while v < 1e4 {
            let c = nice_ceil(v);
            assert!(
                c >= v * (1.0 - 1e-9) && c <= v * 4.0 / 3.0 * (1.0 + 1e-9),
                "{v} -> {c}"
            );
            v *= 1.0137;
        }
    }

    #[test]
    fn panels_share_the_time_axis_and_each_fills_its_own_height() {
        // The experiment's peaks (baseline 0.117, gradient 0.259, feedback 7.641) over
        // different spans of time.
        let curve = |t0: f64, t1: f64, peak: f64| {
            Series::from_pairs(
                (0..=1000)
                    .map(|i| {
                        let t = t0 + (t1 - t0) * f64::from(i) / 1000.0;
                        (
                            t,
                            peak * (std::f64::consts::PI * f64::from(i) / 1000.0).sin(),
                        )
                    })
                    .collect(),
            )
        };
        let (a, b, c) = (
            curve(-0.5, 7.0, 0.117),
            curve(0.0, 7.5, 0.259),
            curve(0.2, 6.0, 7.641),
        );
        let axes = panel_axes(&[&a, &b, &c]);
        assert_eq!(axes.x, (-0.5, 7.5));
        for (s, top) in [&a, &b, &c].iter().zip(&axes.y_max) {
            let peak = s.max();
            // The curve reaches at least 75 % of its panel and stays inside it.
            assert!(
                peak <= *top && peak >= 0.75 * top,
                "peak {peak}, axis {top}"
            );
        }
        // On one shared axis the baseline's peak would have been 1.5 % of the height.
        let shared = axes.y_max.iter().copied().fold(0.0, f64::max);
        assert!(a.max() / shared < 0.02);
        // Empty and NaN-only curves get a unit axis; NaN samples do not widen the time.
        let nan = Series::from_pairs(vec![(100.0, f64::NAN), (1.0, 0.5), (2.0, 0.25)]);
        let axes = panel_axes(&[&Series::default(), &nan]);
        assert_eq!(axes.x, (1.0, 2.0));
        assert_eq!(axes.y_max[0], 1.0);
        assert!((axes.y_max[1] - 0.6).abs() < 1e-12, "{:?}", axes.y_max);
    }
}
