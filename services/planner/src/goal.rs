//! Task-space goals from `planner/goal` (any client may publish one: the QoS admits four
//! publishers): what is accepted, and the trajectory request it becomes.
//!
//! A goal is refused whole (the running trajectory stays) when its way-point count is 0 or past
//! [`MAX_WAYPOINTS`], a way-point is not finite or lies beyond the chain's reach
//! ([`touchplan_kinematics::Chain::reach`]), its `max_speed` is negative, not finite or above
//! what the chain can do ([`touchplan_kinematics::Chain::max_tip_speed`]), or its durations are
//! not finite, negative, or make a segment faster on average than that. `max_speed = 0` (also
//! -0) means the configured `trajectory.max_speed`; durations all 0 mean timing from the limits.
//!
//! Against the robot ([`GoalLimits::workspace`], [`GoalLimits::fixed`]): a way-point outside the
//! configured workspace box (`[goal]` of the planner configuration; by default the reach around
//! the base, above the mounting plane z = 0) is refused, and so is a way-point or any point of
//! the straight path to it that lies within `goal.clearance` of the robot's fixed collision
//! geometry (the URDF `<collision>` shapes of the links before the first actuated joint: the
//! base, the column). Each refusal has a [`GoalRefusal`] code for the acknowledgement.

use nalgebra::{Isometry3, Point3, Vector3};
use touchplan_ipc::{GoalRefusal, MAX_WAYPOINTS, TaskGoal};
use touchplan_kinematics::Chain;
use touchplan_kinematics::geometry::Shape;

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
    /// A way-point lies outside the workspace box.
    #[error(
        "way-point {index} {point:?} is outside the workspace [{min:?}, {max:?}] (planner config [goal])"
    )]
    OutsideWorkspace {
        /// Which.
        index: usize,
        /// Where.
        point: [f64; 3],
        /// The box.
        min: [f64; 3],
        /// The box.
        max: [f64; 3],
    },
    /// A way-point, or the path to it, runs into the robot's fixed collision geometry.
    #[error("{what} comes within {clearance} m of the robot's {link} at {point:?}")]
    InCollision {
        /// "way-point 2" or "the path to way-point 2".
        what: &'static str,
        /// Which way-point.
        index: usize,
        /// The first point found inside.
        point: [f64; 3],
        /// The URDF link whose collision shape it is.
        link: &'static str,
        /// The clearance asked for (m).
        clearance: f64,
    },
}

impl GoalError {
    /// The refusal code of the acknowledgement.
    pub fn refusal(&self) -> GoalRefusal {
        match self {
            Self::Count(_) => GoalRefusal::Count,
            Self::NotFinite(_) => GoalRefusal::NotFinite,
            Self::OutOfReach { .. } => GoalRefusal::OutOfReach,
            Self::Speed { .. } => GoalRefusal::Speed,
            Self::Duration(_) => GoalRefusal::Duration,
            Self::TooFast { .. } => GoalRefusal::TooFast,
            Self::OutsideWorkspace { .. } => GoalRefusal::OutsideWorkspace,
            Self::InCollision { .. } => GoalRefusal::InCollision,
        }
    }
}

/// At most this many fixed collision shapes are checked (the base's; more are ignored).
pub const MAX_FIXED_SHAPES: usize = 8;

/// One collision shape fixed in the world (a link before the first actuated joint).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedShape {
    /// World pose of the shape's frame.
    pub pose: Isometry3<f64>,
    /// The shape.
    pub shape: Shape,
    /// The URDF link (for the refusal's text; leaked once at start, a handful of names).
    pub link: &'static str,
}

impl FixedShape {
    /// Whether `p` (world) lies within `clearance` of the shape.
    pub fn contains(&self, p: &Vector3<f64>, clearance: f64) -> bool {
        let l = self.pose.inverse_transform_point(&Point3::from(*p)).coords;
        match self.shape {
            Shape::Box { size } => (0..3).all(|i| l[i].abs() <= size[i] / 2.0 + clearance),
            Shape::Cylinder { radius, length } => {
                l.z.abs() <= length / 2.0 + clearance && l.x.hypot(l.y) <= radius + clearance
            }
            Shape::Capsule { radius, length } => {
                let z = l.z.clamp(-length / 2.0, length / 2.0);
                (l - Vector3::new(0.0, 0.0, z)).norm() <= radius + clearance
            }
            Shape::Sphere { radius } => l.norm() <= radius + clearance,
        }
    }
}

/// The collision shapes of `chain` that do not move (attached before the first joint).
pub fn fixed_shapes(chain: &Chain) -> [Option<FixedShape>; MAX_FIXED_SHAPES] {
    let mut out = [None; MAX_FIXED_SHAPES];
    let frames = chain.forward(&chain.mid_configuration());
    let fixed = chain.collisions().iter().filter(|c| c.frame.index == 0);
    for (slot, c) in out.iter_mut().zip(fixed) {
        let pose = frames.isometry(&c.frame);
        *slot = Some(FixedShape {
            pose,
            shape: c.shape,
            link: Box::leak(c.link.clone().into_boxed_str()),
        });
    }
    out
}

/// The workspace box (world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Workspace {
    /// Lower corner (m).
    pub min: Vector3<f64>,
    /// Upper corner (m).
    pub max: Vector3<f64>,
}

impl Workspace {
    /// Whether `p` lies inside (boundary included).
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }
}

/// The spacing of the points checked along a path against the fixed geometry (m).
const PATH_STEP: f64 = 0.005;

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
    /// Where way-points may lie.
    pub workspace: Workspace,
    /// The robot's fixed collision geometry.
    pub fixed: [Option<FixedShape>; MAX_FIXED_SHAPES],
    /// How close a way-point or the path may come to the fixed geometry (m).
    pub clearance: f64,
}

impl GoalLimits {
    /// The limits of `chain` with the planner configuration's speed and `[goal]` section.
    pub fn of(chain: &Chain, config: &crate::PlannerConfig) -> Self {
        let reach = chain.reach();
        let g = &config.goal;
        let r = if reach.is_finite() { reach } else { 1e3 };
        Self {
            default_speed: config.trajectory.max_speed,
            speed_limit: chain.max_tip_speed(),
            reach,
            workspace: Workspace {
                min: Vector3::from(g.workspace_min.unwrap_or([-r, -r, 0.0])),
                max: Vector3::from(g.workspace_max.unwrap_or([r, r, r])),
            },
            fixed: fixed_shapes(chain),
            clearance: g.clearance,
        }
    }

    fn collision(&self, p: &Vector3<f64>) -> Option<&'static str> {
        self.fixed
            .iter()
            .flatten()
            .find(|f| f.contains(p, self.clearance))
            .map(|f| f.link)
    }

    /// The first point of the straight path `a -> b` in the fixed geometry (none: clear).
    fn path_collision(
        &self,
        a: &Vector3<f64>,
        b: &Vector3<f64>,
    ) -> Option<(Vector3<f64>, &'static str)> {
        let n = ((b - a).norm() / PATH_STEP).ceil().clamp(1.0, 4000.0) as usize;
        (0..=n).find_map(|i| {
            let p = a + (b - a) * (i as f64 / n as f64);
            self.collision(&p).map(|l| (p, l))
        })
    }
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
        let ws = &limits.workspace;
        if !ws.contains(w) {
            return Err(GoalError::OutsideWorkspace {
                index: i,
                point: (*w).into(),
                min: ws.min.into(),
                max: ws.max.into(),
            });
        }
        if let Some(link) = limits.collision(w) {
            return Err(GoalError::InCollision {
                what: "way-point",
                index: i,
                point: (*w).into(),
                link,
                clearance: limits.clearance,
            });
        }
    }
    let mut prev = from;
    for (i, w) in waypoints.iter().take(n).enumerate() {
        if let Some((p, link)) = limits.path_collision(&prev, w) {
            return Err(GoalError::InCollision {
                what: "the path to way-point",
                index: i,
                point: p.into(),
                link,
                clearance: limits.clearance,
            });
        }
        prev = *w;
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
        workspace: Workspace {
            min: Vector3::new(-REACH, -REACH, 0.0),
            max: Vector3::new(REACH, REACH, REACH),
        },
        fixed: [None; MAX_FIXED_SHAPES],
        clearance: 0.02,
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
            let g = goal(&[[x, 0.0, 0.5]]);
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

    fn crops9() -> (Chain, crate::PlannerConfig) {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
        let chain = Chain::from_urdf_file(&dir.join("robot/crops9.urdf"), "base_link", "tool0")
            .expect("model");
        let config = crate::PlannerConfig::load(&dir.join("planner/default.toml")).expect("config");
        (chain, config)
    }

    #[test]
    fn a_goal_in_the_base_or_below_the_mounting_plane_is_refused_with_its_code() {
        let (chain, config) = crops9();
        let limits = GoalLimits::of(&chain, &config);
        let from = Vector3::new(0.74, -0.61, 0.37); // the experiment's start
        // The origin is inside the base column (URDF base_link collision box).
        let e = accept(&goal(&[[0.0, 0.0, 0.0]]), from, &limits).expect_err("in the base");
        assert_eq!(e.refusal(), GoalRefusal::InCollision, "{e}");
        assert!(e.to_string().contains("base_link"), "{e}");
        let e = accept(&goal(&[[0.05, 0.0, 1.0]]), from, &limits).expect_err("in the column");
        assert_eq!(e.refusal(), GoalRefusal::InCollision, "{e}");
        // Below the mounting plane.
        let e = accept(&goal(&[[0.8, 0.0, -0.1]]), from, &limits).expect_err("below");
        assert_eq!(e.refusal(), GoalRefusal::OutsideWorkspace, "{e}");
        // Both way-points clear, but the straight path between them crosses the column.
        let e = accept(
            &goal(&[[0.5, 0.0, 0.8], [-0.5, 0.0, 0.8]]),
            Vector3::new(0.5, 0.0, 0.8),
            &limits,
        )
        .expect_err("through the column");
        assert!(
            matches!(
                e,
                GoalError::InCollision {
                    what: "the path to way-point",
                    index: 1,
                    ..
                }
            ),
            "{e}"
        );
        // The experiment's line is fine.
        accept(
            &goal(&[[0.7406, -0.6081, 0.3698], [1.0406, 0.2419, 0.3698]]),
            from,
            &limits,
        )
        .expect("the experiment's line");
    }

    #[test]
    fn fixed_shapes_contain_what_they_should() {
        let pose = Isometry3::translation(1.0, 0.0, 0.0);
        let b = FixedShape {
            pose,
            shape: Shape::Box {
                size: Vector3::new(0.2, 0.2, 0.2),
            },
            link: "b",
        };
        assert!(b.contains(&Vector3::new(1.09, 0.0, 0.0), 0.0));
        assert!(!b.contains(&Vector3::new(1.11, 0.0, 0.0), 0.0));
        assert!(b.contains(&Vector3::new(1.11, 0.0, 0.0), 0.02));
        let c = FixedShape {
            pose,
            shape: Shape::Cylinder {
                radius: 0.1,
                length: 0.4,
            },
            link: "c",
        };
        assert!(c.contains(&Vector3::new(1.0, 0.07, 0.19), 0.0));
        assert!(c.contains(&Vector3::new(1.0, 0.08, 0.08), 0.0));
        assert!(!c.contains(&Vector3::new(1.0, 0.0, 0.21), 0.0));
        let s = FixedShape {
            pose,
            shape: Shape::Sphere { radius: 0.1 },
            link: "s",
        };
        assert!(!s.contains(&Vector3::new(1.08, 0.08, 0.0), 0.0));
        let k = FixedShape {
            pose,
            shape: Shape::Capsule {
                radius: 0.1,
                length: 0.4,
            },
            link: "k",
        };
        assert!(k.contains(&Vector3::new(1.0, 0.0, 0.29), 0.0));
        assert!(!k.contains(&Vector3::new(1.0, 0.0, 0.31), 0.0));
    }
}
