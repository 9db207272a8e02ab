//! Task-space trajectories `w_d(t)`, `w_dot_d(t)` for eq. (8): straight lines through
//! waypoints with quintic (minimum-jerk) timing.
//!
//! Each segment is a quintic polynomial in time per axis with position, velocity and
//! acceleration given at both ends. Between waypoints the boundary velocity and acceleration are
//! zero: the segment is the straight line `p0 + (p1 - p0) s(tau)` with the minimum-jerk profile
//! `s = 10 tau^3 - 15 tau^4 + 6 tau^5`, stopping at every waypoint (no blending; the paper's
//! experiment is a single straight line).
//!
//! Replacing the trajectory at run time ([`Trajectory::replan`]) starts from the *current
//! desired* state, position, velocity and acceleration: the first new segment is the quintic from
//! that state to the first waypoint at rest, so `w_d`, `w_dot_d` and `w_dot_dot_d` are
//! continuous (no jump in the commanded joint velocity). If the trajectory was moving, that first
//! segment bends away from the straight line as much as the initial velocity requires.
//!
//! Durations: explicit per segment, or from limits: a rest-to-rest segment of length `L` has
//! peak speed `1.875 L / T` and peak acceleration `5.7735 L / T^2`, so
//! `T = max(1.875 L / v_max, sqrt(5.7735 L / a_max))`; a first segment starting with speed `v0`
//! gets at least `3 v0 / a_max` to absorb it.
//!
//! ```
//! use touchplan_planner::trajectory::{Timing, Trajectory};
//! use nalgebra::Vector3;
//!
//! let mut traj = Trajectory::hold(Vector3::zeros());
//! traj.replan(&[Vector3::new(0.2, 0.0, 0.0)], Timing::Durations(&[2.0])).unwrap();
//! for _ in 0..1000 { traj.advance(1e-3); }
//! let s = traj.sample();
//! assert!((s.position.x - 0.1).abs() < 1e-12); // half way at half time
//! assert!((s.velocity.x - 1.875 * 0.2 / 2.0).abs() < 1e-9); // peak speed
//! ```

use nalgebra::Vector3;

/// Maximum number of segments (waypoints) of one trajectory.
pub const MAX_SEGMENTS: usize = 32;

/// Desired task-space state at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// `w_d`.
    pub position: Vector3<f64>,
    /// `w_dot_d`.
    pub velocity: Vector3<f64>,
    /// `w_dot_dot_d`.
    pub acceleration: Vector3<f64>,
}

/// How segment durations are chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Timing<'a> {
    /// From a maximum speed (m/s) and acceleration (m/s^2).
    Limits {
        /// Peak speed along the line.
        max_speed: f64,
        /// Peak acceleration along the line.
        max_accel: f64,
    },
    /// One duration (s) per waypoint.
    Durations(&'a [f64]),
}

/// Why a trajectory was refused (the old one stays in effect).
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// No waypoints, or more than [`MAX_SEGMENTS`].
    #[error("need 1..={MAX_SEGMENTS} waypoints, got {0}")]
    Count(usize),
    /// A waypoint is not finite.
    #[error("waypoint {0} is not finite")]
    NotFinite(usize),
    /// Durations do not match the waypoints or are not positive and finite.
    #[error("duration {0} is missing, not finite or not positive")]
    Duration(usize),
    /// Speed or acceleration limit not positive and finite.
    #[error("max_speed and max_accel must be positive and finite")]
    Limits,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Segment {
    /// Polynomial coefficients `c0..c5` in local time.
    c: [Vector3<f64>; 6],
    duration: f64,
    /// The end point, returned exactly at and after `duration` (the end state is at rest).
    end: Vector3<f64>,
}

impl Segment {
    fn hold(p: Vector3<f64>) -> Self {
        let z = Vector3::zeros();
        Self {
            c: [p, z, z, z, z, z],
            duration: 0.0,
            end: p,
        }
    }

    /// Quintic from (p0, v0, a0) to (p1, v1 = 0, a1 = 0) in time `t`.
    fn quintic(
        p0: Vector3<f64>,
        v0: Vector3<f64>,
        a0: Vector3<f64>,
        p1: Vector3<f64>,
        t: f64,
    ) -> Self {
        let d = p1 - p0;
        let (t2, t3) = (t * t, t * t * t);
        let c3 = (d * 20.0 - v0 * (12.0 * t) - a0 * (3.0 * t2)) / (2.0 * t3);
        let c4 = (d * -30.0 + v0 * (16.0 * t) + a0 * (3.0 * t2)) / (2.0 * t3 * t);
        let c5 = (d * 12.0 - v0 * (6.0 * t) - a0 * t2) / (2.0 * t3 * t2);
        Self {
            c: [p0, v0, a0 * 0.5, c3, c4, c5],
            duration: t,
            end: p1,
        }
    }

    fn eval(&self, t: f64) -> Sample {
        let c = &self.c;
        if t >= self.duration {
            let z = Vector3::zeros();
            return Sample {
                position: self.end,
                velocity: z,
                acceleration: z,
            };
        }
        let t = t.max(0.0);
        Sample {
            position: c[0] + (c[1] + (c[2] + (c[3] + (c[4] + c[5] * t) * t) * t) * t) * t,
            velocity: c[1]
                + (c[2] * 2.0 + (c[3] * 3.0 + (c[4] * 4.0 + c[5] * (5.0 * t)) * t) * t) * t,
            acceleration: c[2] * 2.0 + (c[3] * 6.0 + (c[4] * 12.0 + c[5] * (20.0 * t)) * t) * t,
        }
    }

    fn end(&self) -> Vector3<f64> {
        self.end
    }
}

/// A task-space trajectory of up to [`MAX_SEGMENTS`] segments, fixed size (no allocation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trajectory {
    segments: [Segment; MAX_SEGMENTS],
    count: usize,
    index: usize,
    t: f64,
}

impl Trajectory {
    /// Standing still at `p`.
    pub fn hold(p: Vector3<f64>) -> Self {
        let seg = Segment::hold(p);
        Self {
            segments: [seg; MAX_SEGMENTS],
            count: 1,
            index: 0,
            t: 0.0,
        }
    }

    /// Standing at `p` now with velocity `v`, coming to rest smoothly: used when starting
    /// mid-motion so that `w_dot_d` starts at the current task velocity.
    pub fn stop_from(p: Vector3<f64>, v: Vector3<f64>, max_accel: f64) -> Self {
        let speed = v.norm();
        if !(speed > 0.0 && speed.is_finite() && max_accel > 0.0) {
            return Self::hold(p);
        }
        let t = (3.0 * speed / max_accel).max(1e-3);
        // for a quintic from (p, v, 0) to rest the distance v t / 2 gives a monotone stop
        let mut out = Self::hold(p);
        out.segments[0] = Segment::quintic(p, v, Vector3::zeros(), p + v * (0.5 * t), t);
        out
    }

    /// The desired state now.
    pub fn sample(&self) -> Sample {
        self.segments[self.index].eval(self.t)
    }

    /// Advances time by `dt` (s), crossing into later segments as needed.
    pub fn advance(&mut self, dt: f64) {
        if !(dt > 0.0 && dt.is_finite()) {
            return;
        }
        self.t += dt;
        while self.t > self.segments[self.index].duration && self.index + 1 < self.count {
            self.t -= self.segments[self.index].duration;
            self.index += 1;
        }
        let last = self.segments[self.index].duration;
        if self.index + 1 == self.count && self.t > last {
            self.t = last;
        }
    }

    /// The position in time `(segment, local time)`: with [`Self::restore_clock`] a cheap way
    /// to undo an [`Self::advance`].
    pub fn clock(&self) -> (usize, f64) {
        (self.index, self.t)
    }

    /// Restores a [`Self::clock`] taken from this trajectory (ignored if out of range).
    pub fn restore_clock(&mut self, clock: (usize, f64)) {
        if clock.0 < self.count {
            self.index = clock.0;
            self.t = clock.1;
        }
    }

    /// How far into the current segment (0..=1 of its duration; 1 for a hold).
    pub fn segment_fraction(&self) -> f64 {
        let d = self.segments[self.index].duration;
        if d > 0.0 {
            (self.t / d).clamp(0.0, 1.0)
        } else {
            1.0
        }
    }

    /// True once the last waypoint is reached (and held).
    pub fn is_done(&self) -> bool {
        self.index + 1 == self.count && self.t >= self.segments[self.index].duration
    }

    /// Time left until the last waypoint, s.
    pub fn remaining(&self) -> f64 {
        let rest: f64 = self.segments[self.index + 1..self.count]
            .iter()
            .map(|s| s.duration)
            .sum();
        (self.segments[self.index].duration - self.t).max(0.0) + rest
    }

    /// The final waypoint.
    pub fn goal(&self) -> Vector3<f64> {
        self.segments[self.count - 1].end()
    }

    /// Replaces the trajectory by one through `waypoints`, starting from the current desired
    /// state (continuous position, velocity and acceleration). On error nothing changes.
    pub fn replan(
        &mut self,
        waypoints: &[Vector3<f64>],
        timing: Timing<'_>,
    ) -> Result<(), TrajectoryError> {
        if waypoints.is_empty() || waypoints.len() > MAX_SEGMENTS {
            return Err(TrajectoryError::Count(waypoints.len()));
        }
        if let Some(i) = waypoints
            .iter()
            .position(|w| !w.iter().all(|x| x.is_finite()))
        {
            return Err(TrajectoryError::NotFinite(i));
        }
        match timing {
            Timing::Limits {
                max_speed,
                max_accel,
            } => {
                let ok = |x: f64| x > 0.0 && x.is_finite();
                if !ok(max_speed) || !ok(max_accel) {
                    return Err(TrajectoryError::Limits);
                }
            }
            Timing::Durations(d) => {
                if let Some(i) = (0..waypoints.len())
                    .find(|&i| d.get(i).is_none_or(|t| !(*t > 0.0 && t.is_finite())))
                {
                    return Err(TrajectoryError::Duration(i));
                }
            }
        }
        let now = self.sample();
        let mut start = now;
        let mut out = *self;
        for (i, w) in waypoints.iter().enumerate() {
            let duration = match timing {
                Timing::Durations(d) => d[i],
                Timing::Limits {
                    max_speed,
                    max_accel,
                } => {
                    let l = (w - start.position).norm();
                    let v0 = start.velocity.norm();
                    (1.875 * l / max_speed)
                        .max((5.7735 * l / max_accel).sqrt())
                        .max(3.0 * v0 / max_accel)
                        .max(1e-3)
                }
            };
            out.segments[i] = Segment::quintic(
                start.position,
                start.velocity,
                start.acceleration,
                *w,
                duration,
            );
            start = Sample {
                position: *w,
                velocity: Vector3::zeros(),
                acceleration: Vector3::zeros(),
            };
        }
        out.count = waypoints.len();
        out.index = 0;
        out.t = 0.0;
        *self = out;
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn rest_to_rest_straight_lines_through_waypoints() {
        let mut traj = Trajectory::hold(Vector3::zeros());
        let wps = [Vector3::new(0.3, 0.0, 0.0), Vector3::new(0.3, 0.4, 0.0)];
        traj.replan(
            &wps,
            Timing::Limits {
                max_speed: 0.1,
                max_accel: 1.0,
            },
        )
        .unwrap();
        assert!((traj.remaining() - (1.875 * 0.3 / 0.1 + 1.875 * 0.4 / 0.1)).abs() < 1e-12);
        let dt = 1e-3;
        let mut max_speed: f64 = 0.0;
        let mut prev = traj.sample();
        let mut at_corner = None;
        while !traj.is_done() {
            traj.advance(dt);
            let s = traj.sample();
            max_speed = max_speed.max(s.velocity.norm());
            // straight: on the first leg y = 0, on the second x = 0.3
            assert!(s.position.y.abs() < 1e-12 || (s.position.x - 0.3).abs() < 1e-12);
            // the numerical derivative of the position is the velocity
            let fd = (s.position - prev.position) / dt;
            assert!((fd - 0.5 * (s.velocity + prev.velocity)).norm() < 1e-4);
            if (s.position - wps[0]).norm() < 1e-9 && at_corner.is_none() {
                at_corner = Some(s);
            }
            prev = s;
        }
        assert!(max_speed <= 0.1 + 1e-9 && max_speed > 0.099);
        let corner = at_corner.expect("passes the first waypoint");
        assert!(corner.velocity.norm() < 1e-6, "rests at the waypoint");
        assert_eq!(traj.sample().position, wps[1]);
        assert_eq!(traj.sample().velocity, Vector3::zeros());
    }

    #[test]
    fn replanning_mid_motion_is_continuous() {
        let mut traj = Trajectory::hold(Vector3::zeros());
        traj.replan(&[Vector3::new(1.0, 0.0, 0.0)], Timing::Durations(&[4.0]))
            .unwrap();
        for _ in 0..1300 {
            traj.advance(1e-3);
        }
        let before = traj.sample();
        assert!(before.velocity.norm() > 0.1 && before.acceleration.norm() > 0.01);
        traj.replan(
            &[Vector3::new(0.0, 0.5, 0.2)],
            Timing::Limits {
                max_speed: 0.2,
                max_accel: 0.5,
            },
        )
        .unwrap();
        let after = traj.sample();
        assert!((after.position - before.position).norm() < 1e-12);
        assert!((after.velocity - before.velocity).norm() < 1e-12);
        assert!((after.acceleration - before.acceleration).norm() < 1e-12);
        let mut last = after;
        while !traj.is_done() {
            traj.advance(1e-3);
            let s = traj.sample();
            assert!(
                (s.velocity - last.velocity).norm() < 1e-3,
                "velocity continuous"
            );
            last = s;
        }
        assert!((last.position - Vector3::new(0.0, 0.5, 0.2)).norm() < 1e-12);
    }

    #[test]
    fn stop_from_starts_at_the_given_velocity_and_ends_at_rest() {
        let v = Vector3::new(0.1, -0.05, 0.0);
        let mut traj = Trajectory::stop_from(Vector3::new(1.0, 1.0, 1.0), v, 0.5);
        assert!((traj.sample().velocity - v).norm() < 1e-15);
        while !traj.is_done() {
            traj.advance(1e-3);
            // monotone stop: never reverses
            assert!(traj.sample().velocity.dot(&v) >= -1e-12);
        }
        assert!(traj.sample().velocity.norm() < 1e-12);
    }

    #[test]
    fn bad_requests_change_nothing() {
        let mut traj = Trajectory::hold(Vector3::zeros());
        let before = traj;
        assert_eq!(
            traj.replan(&[], Timing::Durations(&[])),
            Err(TrajectoryError::Count(0))
        );
        let nan = [Vector3::new(f64::NAN, 0.0, 0.0)];
        assert_eq!(
            traj.replan(&nan, Timing::Durations(&[1.0])),
            Err(TrajectoryError::NotFinite(0))
        );
        let w = [Vector3::x(), Vector3::y()];
        assert_eq!(
            traj.replan(&w, Timing::Durations(&[1.0])),
            Err(TrajectoryError::Duration(1))
        );
        assert_eq!(
            traj.replan(
                &w,
                Timing::Limits {
                    max_speed: 0.0,
                    max_accel: 1.0
                }
            ),
            Err(TrajectoryError::Limits)
        );
        assert_eq!(traj, before);
    }
}
