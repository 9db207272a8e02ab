//! Task-space goals from `planner/goal` (any client may publish one: the QoS admits four
//! publishers): what is accepted, and the trajectory request it becomes.
//!
//! A goal is refused whole (the running trajectory stays) when its way-point count is 0 or past
//! [`MAX_WAYPOINTS`], a way-point is not finite or lies beyond the chain's reach
//! ([`touchplan_kinematics::Chain::reach`]), its `max_speed` is negative, not finite or above
//! what the chain can do ([`touchplan_kinematics::Chain::max_tip_speed`]), or its durations are
//! not finite, negative, or make a segment faster on average than that. `max_speed = 0` (also
//! -0) means the configured `trajectory.max_speed`; durations all 0 mean timing from the limits.

use nalgebra::Vector3;
use touchplan_ipc::{MAX_WAYPOINTS, TaskGoal};

/// Why a goal was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GoalError {
    /// No way-points or more than the capacity.
    #[error("need 1..={MAX_WAYPOINTS} way-points, got {0}")]
    Count(u32),
    /// A way-point is not finite.
    #[error("way-point {0} is not finite")]
    NotFinite(usize),
    /// A way-point lies beyond the chain's reach.
    #[error("way-point {index} is {distance:.3} m from the base, beyond the reach of {reach:.3} m")]
    OutOfReach {
        /// Which.
        index: usize,
        /// Its distance from the base (m).
        distance: f64,
        /// The chain's reach (m).
        reach: f64,
    },
    /// `max_speed` is negative, not finite or above what the chain can do.
    #[error("max_speed {found} m/s: must be 0 (the default) or in (0, {limit:.3}] m/s")]
    Speed {
        /// What the goal asked.
        found: f64,
        /// The chain's tip-speed bound.
        limit: f64,
    },
    /// A duration is negative or not finite.
    #[error("duration {0} is negative or not finite")]
    Duration(usize),
    /// A segment's duration makes it faster on average than the configured speed.
    #[error("segment {index} would average {speed:.3} m/s, above the chain's {limit:.3} m/s")]
    TooFast {
        /// Which segment (way-point index).
        index: usize,
        /// Its average speed (m/s).
        speed: f64,
        /// The chain's tip-speed bound.
        limit: f64,
    },
}

/// How an accepted goal is timed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GoalTiming {
    /// From the limits: this peak speed (m/s) and the configured acceleration.
    Speed(f64),
    /// One duration (s) per way-point.
    Durations([f64; MAX_WAYPOINTS]),
}

/// An accepted goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    /// The way-points (`count` used).
    pub waypoints: [Vector3<f64>; MAX_WAYPOINTS],
    /// Number of way-points.
    pub count: usize,
    /// Timing.
    pub timing: GoalTiming,
}

impl Goal {
    /// The way-points in use.
    pub fn waypoints(&self) -> &[Vector3<f64>] {
        &self.waypoints[..self.count]
    }
}

/// The bounds a goal is checked against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalLimits {
    /// `trajectory.max_speed`: the speed of a goal with `max_speed = 0` (m/s).
    pub default_speed: f64,
    /// The fastest a goal may ask for (m/s): [`touchplan_kinematics::Chain::max_tip_speed`].
    pub speed_limit: f64,
    /// The farthest a way-point may lie from the base (m): [`touchplan_kinematics::Chain::reach`].
    pub reach: f64,
}

/// Checks a goal against `limits`; `from` is the current desired position (the start of the
/// first segment). Allocates nothing.
pub fn accept(g: &TaskGoal, from: Vector3<f64>, limits: &GoalLimits) -> Result<Goal, GoalError> {
    let (reach, max_speed) = (limits.reach, limits.speed_limit);
    let n = g.count as usize;
    if n == 0 || n > MAX_WAYPOINTS {
        return Err(GoalError::Count(g.count));
    }
    let mut waypoints = [Vector3::zeros(); MAX_WAYPOINTS];
    for (i, (w, src)) in waypoints.iter_mut().zip(&g.waypoints).take(n).enumerate() {
        *w = Vector3::from(*src);
        if !w.iter().all(|x| x.is_finite()) {
            return Err(GoalError::NotFinite(i));
        }
        let distance = w.norm();
        if distance > reach {
            return Err(GoalError::OutOfReach {
                index: i,
                distance,
                reach,
            });
        }
    }
    let d = &g.durations[..n];
    if let Some(i) = d.iter().position(|t| !(t.is_finite() && *t >= 0.0)) {
        return Err(GoalError::Duration(i));
    }
    let timing = if d.iter().all(|t| *t > 0.0) {
        let mut prev = from;
        for (i, (w, t)) in waypoints.iter().zip(d).enumerate() {
            let speed = (w - prev).norm() / t;
            if speed > max_speed {
                return Err(GoalError::TooFast {
                    index: i,
                    speed,
                    limit: max_speed,
                });
            }
            prev = *w;
        }
        let mut durations = [0.0; MAX_WAYPOINTS];
        durations[..n].copy_from_slice(d);
        GoalTiming::Durations(durations)
    } else if g.max_speed == 0.0 {
        GoalTiming::Speed(limits.default_speed)
    } else if g.max_speed > 0.0 && g.max_speed <= max_speed {
        GoalTiming::Speed(g.max_speed)
    } else {
        return Err(GoalError::Speed {
            found: g.max_speed,
            limit: max_speed,
        });
    };
    Ok(Goal {
        waypoints,
        count: n,
        timing,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const REACH: f64 = 2.0;
    const SPEED: f64 = 0.1;
    const LIMITS: GoalLimits = GoalLimits {
        default_speed: 0.05,
        speed_limit: SPEED,
        reach: REACH,
    };

    fn goal(points: &[[f64; 3]]) -> TaskGoal {
        let mut g = TaskGoal {
            count: points.len() as u32,
            ..Default::default()
        };
        g.waypoints[..points.len()].copy_from_slice(points);
        g
    }

    fn check(g: &TaskGoal) -> Result<Goal, GoalError> {
        accept(g, Vector3::new(1.0, 0.0, 1.0), &LIMITS)
    }

    #[test]
    fn a_plain_goal_is_timed_from_the_configured_speed() {
        let g = goal(&[[1.0, 0.2, 1.0], [1.0, -0.2, 1.0]]);
        let a = check(&g).expect("accepted");
        assert_eq!(a.count, 2);
        assert_eq!(a.waypoints()[1], Vector3::new(1.0, -0.2, 1.0));
        assert_eq!(a.timing, GoalTiming::Speed(LIMITS.default_speed));
        let mut faster = g;
        faster.max_speed = 0.08;
        assert_eq!(check(&faster).expect("ok").timing, GoalTiming::Speed(0.08));
        let mut neg_zero = g;
        neg_zero.max_speed = -0.0;
        assert_eq!(
            check(&neg_zero).expect("ok").timing,
            GoalTiming::Speed(LIMITS.default_speed)
        );
    }

    #[test]
    fn counts_points_and_speeds_out_of_range_are_refused() {
        let mut g = goal(&[[1.0, 0.0, 1.0]]);
        for c in [0, MAX_WAYPOINTS as u32 + 1, u32::MAX] {
            g.count = c;
            assert_eq!(check(&g), Err(GoalError::Count(c)));
        }
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let g = goal(&[[1.0, 0.0, 1.0], [x, 0.0, 1.0]]);
            assert_eq!(check(&g), Err(GoalError::NotFinite(1)));
        }
        for x in [1e308, 3.0] {
            let g = goal(&[[x, 0.0, 0.0]]);
            assert!(
                matches!(check(&g), Err(GoalError::OutOfReach { index: 0, .. })),
                "{x}"
            );
        }
        for s in [f64::NAN, f64::INFINITY, -1.0, 1e308, SPEED * 1.01] {
            let mut g = goal(&[[1.0, 0.1, 1.0]]);
            g.max_speed = s;
            assert!(matches!(check(&g), Err(GoalError::Speed { .. })), "{s}");
        }
    }

    #[test]
    fn durations_must_be_finite_and_not_too_fast() {
        let mut g = goal(&[[1.0, 0.1, 1.0], [1.0, 0.2, 1.0]]);
        g.durations[..2].copy_from_slice(&[2.0, 1.0]);
        let a = check(&g).expect("0.05 and 0.1 m/s");
        assert!(matches!(a.timing, GoalTiming::Durations(d) if d[..2] == [2.0, 1.0]));
        for (bad, at) in [(f64::NAN, 1), (f64::INFINITY, 1), (-1.0, 1)] {
            let mut b = g;
            b.durations[1] = bad;
            assert_eq!(check(&b), Err(GoalError::Duration(at)), "{bad}");
        }
        let mut fast = g;
        fast.durations[1] = 1e-9;
        assert!(matches!(
            check(&fast),
            Err(GoalError::TooFast { index: 1, .. })
        ));
        // Durations partly zero: timed from the limits (as documented).
        let mut mixed = g;
        mixed.durations[1] = 0.0;
        assert_eq!(
            check(&mixed).expect("ok").timing,
            GoalTiming::Speed(LIMITS.default_speed)
        );
    }
}
