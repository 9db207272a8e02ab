//! The numbers of the table: one row per controller.

use crate::run::{Run, Series};

/// The force level whose undershoot after contact the table reports (N).
pub const RELEASE_LEVEL_N: f64 = 10.0;
/// The window at the end of the run whose mean is "force at the end" (s).
pub const END_WINDOW_S: f64 = 0.2;

/// Which line the path deviation was measured against.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeviationReference {
    /// The straight line(s) from w_d at the goal's arrival through the goal's way-points.
    GoalLine,
    /// The planner's desired position w_d (no goal in the recording).
    Desired,
    /// No planner status recorded.
    None,
}

/// The metrics of one run. Times are seconds; windows start at the run's time zero (the goal)
/// when the recording has a goal, else at its start.
#[derive(Debug, Clone, PartialEq)]
pub struct Metrics {
    /// The controller's label.
    pub label: String,
    /// The contact threshold used (N).
    pub threshold: f64,
    /// Largest |F| on the tactile module (N).
    pub peak_force: f64,
    /// Time with |F| above the threshold (s).
    pub time_above: f64,
    /// Mean |F| over the last [`END_WINDOW_S`] of the run (N).
    pub force_end: f64,
    /// First time |F| exceeds the threshold (s), if it does.
    pub first_contact: Option<f64>,
    /// Time from the first contact until |F| falls below [`RELEASE_LEVEL_N`] for good (stays
    /// below it to the end); `Some(0)` if it never reached that level after contact; `None` if
    /// it is above it at the end, or there was no contact.
    pub release_time: Option<f64>,
    /// Largest distance of the end effector from the commanded line (m).
    pub max_deviation: f64,
    /// What `max_deviation` was measured against.
    pub deviation_reference: DeviationReference,
    /// Largest |q_dot_i| of any joint (rad/s; m/s for the lift).
    pub peak_joint_speed: f64,
    /// Largest q_dot^T q_dot.
    pub peak_q_dot_sq: f64,
}

impl Metrics {
    /// The metrics of `run` with contact threshold `threshold` (N).
    pub fn of(run: &Run, threshold: f64) -> Self {
        let from = if run.goal.is_some() { 0.0 } else { f64::MIN };
        let force = run.force.since(from);
        let first_contact = force
            .t
            .iter()
            .zip(&force.v)
            .find(|(_, v)| **v > threshold)
            .map(|(t, _)| *t);
        let (max_deviation, deviation_reference) = deviation(run);
        Self {
            label: run.label.clone(),
            threshold,
            peak_force: nan_to_zero(force.max()),
            time_above: time_above(&force, threshold),
            force_end: end_mean(&force, END_WINDOW_S),
            first_contact,
            release_time: first_contact.and_then(|tc| release(&force, tc, RELEASE_LEVEL_N)),
            max_deviation,
            deviation_reference,
            peak_joint_speed: nan_to_zero(run.joint_speed.since(from).max()),
            peak_q_dot_sq: nan_to_zero(run.q_dot_sq.since(from).max()),
        }
    }
}

fn nan_to_zero(v: f64) -> f64 {
    if v.is_finite() { v } else { 0.0 }
}

/// Sum of the sample intervals that start above `level`.
pub fn time_above(s: &Series, level: f64) -> f64 {
    s.t.windows(2)
        .zip(&s.v)
        .filter(|(_, v)| **v > level)
        .map(|(w, _)| w[1] - w[0])
        .sum()
}

/// Mean of the samples within `window` of the last one.
pub fn end_mean(s: &Series, window: f64) -> f64 {
    let Some(&t_end) = s.t.last() else {
        return 0.0;
    };
    let i = s.t.partition_point(|&t| t < t_end - window);
    let tail = &s.v[i..];
    tail.iter().sum::<f64>() / tail.len() as f64
}

/// Time from `t_contact` until the series falls below `level` for good.
pub fn release(s: &Series, t_contact: f64, level: f64) -> Option<f64> {
    let start = s.t.partition_point(|&t| t < t_contact);
    let last_at_or_above = (start..s.len()).rev().find(|&i| s.v[i] >= level);
    match last_at_or_above {
        None => Some(0.0),
        Some(i) if i + 1 < s.len() => Some(s.t[i + 1] - t_contact),
        Some(_) => None,
    }
}

/// Distance of `p` from the segment `a`..`b`.
pub fn point_segment_distance(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let ap = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
    let len2 = ab.iter().map(|x| x * x).sum::<f64>();
    let s = if len2 > 0.0 {
        (ap.iter().zip(&ab).map(|(x, y)| x * y).sum::<f64>() / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (0..3)
        .map(|k| (ap[k] - s * ab[k]).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Distance of `p` from the polyline through `points`.
pub fn polyline_distance(p: [f64; 3], points: &[[f64; 3]]) -> f64 {
    match points {
        [] => f64::NAN,
        [a] => point_segment_distance(p, *a, *a),
        _ => points
            .windows(2)
            .map(|w| point_segment_distance(p, w[0], w[1]))
            .fold(f64::INFINITY, f64::min),
    }
}

fn deviation(run: &Run) -> (f64, DeviationReference) {
    if run.ee.is_empty() {
        return (0.0, DeviationReference::None);
    }
    if let Some(goal) = run.goal.as_ref().filter(|g| !g.waypoints.is_empty()) {
        // The line starts where the planner was told to be when the goal arrived.
        let i = run.ee.partition_point(|e| e.t <= goal.t);
        let start = run.ee[i.saturating_sub(1)].w_d;
        let mut line = vec![start];
        line.extend(goal.waypoints.iter().copied());
        let d = run.ee[i..]
            .iter()
            .map(|e| polyline_distance(e.w, &line))
            .filter(|d| d.is_finite())
            .fold(0.0, f64::max);
        return (d, DeviationReference::GoalLine);
    }
    let d = run
        .ee
        .iter()
        .map(|e| {
            (0..3)
                .map(|k| (e.w[k] - e.w_d[k]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .filter(|d| d.is_finite())
        .fold(0.0, f64::max);
    (d, DeviationReference::Desired)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::{EePoint, Goal};

    fn series(f: impl Fn(f64) -> f64, t_end: f64, dt: f64) -> Series {
        let n = (t_end / dt).round() as usize;
        Series::from_pairs((0..=n).map(|i| (i as f64 * dt, f(i as f64 * dt))).collect())
    }

    /// A triangle: 0 until 1 s, up to 20 N at 2 s, down to 4 N at 4 s, then 4 N until 6 s.
    fn triangle(t: f64) -> f64 {
        if t < 1.0 {
            0.0
        } else if t < 2.0 {
            20.0 * (t - 1.0)
        } else if t < 4.0 {
            20.0 - 8.0 * (t - 2.0)
        } else {
            4.0
        }
    }

    fn run_with_force(f: Series) -> Run {
        Run {
            label: "synthetic".into(),
            force: f,
            ..Default::default()
        }
    }

    #[test]
    fn force_metrics_of_a_known_triangle() {
        let dt = 0.001;
        let run = run_with_force(series(triangle, 6.0, dt));
        let m = Metrics::of(&run, 2.0);
        assert!((m.peak_force - 20.0).abs() < 1e-9);
        // Above 2 N from t = 1.1 s to the end (the force ends at 4 N).
        assert!(
            (m.time_above - (6.0 - 1.1)).abs() < 2.0 * dt,
            "{}",
            m.time_above
        );
        assert!((m.force_end - 4.0).abs() < 1e-9);
        assert!((m.first_contact.expect("contact") - 1.1).abs() < 2.0 * dt);
        // 10 N on the way down at t = 2 + 10/8 = 3.25 s: 2.15 s after the first contact.
        let r = m.release_time.expect("released");
        assert!((r - 2.15).abs() < 2.0 * dt, "{r}");
    }

    #[test]
    fn release_is_none_when_the_force_stays_high_and_zero_when_it_never_got_high() {
        let high = run_with_force(series(|t| if t > 1.0 { 25.0 } else { 0.0 }, 3.0, 0.01));
        let m = Metrics::of(&high, 2.0);
        assert_eq!(m.release_time, None);
        assert!((m.time_above - 2.0).abs() < 0.02);
        let low = run_with_force(series(|t| if t > 1.0 { 5.0 } else { 0.0 }, 3.0, 0.01));
        assert_eq!(Metrics::of(&low, 2.0).release_time, Some(0.0));
        let none = run_with_force(series(|_| 0.5, 3.0, 0.01));
        let m = Metrics::of(&none, 2.0);
        assert_eq!(m.first_contact, None);
        assert_eq!(m.release_time, None);
        assert_eq!(m.time_above, 0.0);
    }

    #[test]
    fn a_dip_below_the_level_before_the_last_crossing_does_not_count() {
        // 12 N, a dip to 8 N at 2 s, 12 N again, below for good from 3 s.
        let s = series(
            |t| {
                if t < 1.0 {
                    0.0
                } else if (2.0..2.1).contains(&t) {
                    8.0
                } else if t < 3.0 {
                    12.0
                } else {
                    6.0
                }
            },
            4.0,
            0.01,
        );
        let m = Metrics::of(&run_with_force(s), 2.0);
        let r = m.release_time.expect("released");
        assert!((r - 2.0).abs() < 0.02, "{r}");
    }

    #[test]
    fn deviation_from_the_goal_line() {
        // Line from (0,0,0) to (1,0,0); the end effector bulges 3 mm in y halfway.
        let ee: Vec<EePoint> = (0..=100)
            .map(|i| {
                let s = i as f64 / 100.0;
                let bulge = 0.003 * (std::f64::consts::PI * s).sin();
                EePoint {
                    t: s,
                    w: [s, bulge, 0.0],
                    w_d: [s, 0.0, 0.0],
                }
            })
            .collect();
        let mut run = Run {
            ee,
            goal: Some(Goal {
                t: 0.0,
                waypoints: vec![[1.0, 0.0, 0.0]],
                durations: vec![1.0],
            }),
            ..Default::default()
        };
        let m = Metrics::of(&run, 2.0);
        assert_eq!(m.deviation_reference, DeviationReference::GoalLine);
        assert!(
            (m.max_deviation - 0.003).abs() < 1e-6,
            "{}",
            m.max_deviation
        );
        // Without a goal: against w_d, the same here.
        run.goal = None;
        let m = Metrics::of(&run, 2.0);
        assert_eq!(m.deviation_reference, DeviationReference::Desired);
        assert!((m.max_deviation - 0.003).abs() < 1e-6);
    }

    #[test]
    fn geometry_helpers() {
        let d = point_segment_distance([0.5, 1.0, 0.0], [0.0; 3], [1.0, 0.0, 0.0]);
        assert!((d - 1.0).abs() < 1e-12);
        // Past the end: distance to the end point.
        let d = point_segment_distance([2.0, 0.0, 0.0], [0.0; 3], [1.0, 0.0, 0.0]);
        assert!((d - 1.0).abs() < 1e-12);
        let d = polyline_distance(
            [1.0, 0.5, 0.0],
            &[[0.0; 3], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]],
        );
        assert!(d.abs() < 1e-12);
    }

    #[test]
    fn joint_speed_and_q_dot_sq_peaks() {
        let run = Run {
            joint_speed: series(|t| 0.5 * t, 2.0, 0.01),
            q_dot_sq: series(|t| t * t, 2.0, 0.01),
            ..Default::default()
        };
        let m = Metrics::of(&run, 2.0);
        assert!((m.peak_joint_speed - 1.0).abs() < 1e-12);
        assert!((m.peak_q_dot_sq - 4.0).abs() < 1e-12);
        assert_eq!(m.peak_force, 0.0);
    }
}
