//! Secondary costs `H = eps_lim l_lim + eps_coll l_coll`, eq. (9), and their gradients.
//!
//! They act only through the nullspace term `-alpha N_w dH/dq^T` of eqs. (8) and (15).
//!
//! # Joint limits `l_lim`
//!
//! Two standard costs ([`JointLimitKind`]), summed over the joints with finite limits
//! (continuous joints and inactive joints contribute nothing):
//!
//! * `MidRange` (Liegeois 1977): `l = sum ((q_i - m_i) / (u_i - l_i))^2`, the normalised distance
//!   to mid-range `m_i`. Smooth everywhere, a gentle pull to the middle.
//! * `Barrier` (Zghal et al. 1990, the kind of cost ref. \[28\] of the paper uses, growing near the limits):
//!   `l = sum ( (u_i - l_i)^2 / (4 (u_i - q_i)(q_i - l_i)) - 1 )`, zero at mid-range and infinite
//!   at a limit. Beyond `1e-3` of the range from a limit (or outside the range) the gradient is
//!   held at its value there, so it stays finite and points back inside.
//!
//! # Collision avoidance `l_coll`
//!
//! Robot bodies are capsules fixed on links (a segment `a..b` in the link frame and a radius; a
//! sphere is a capsule with `a = b`), obstacles are capsules or spheres in the world frame (the
//! scene config). For each body/obstacle pair with clearance `d` (surface distance) below the
//! activation distance `d_act`:
//!
//! ```text
//! l = 1/2 ((d_act - d) / d_act)^2,   dl/dq = -(d_act - d) / d_act^2 * n^T J(p)
//! ```
//!
//! with `p` the closest point on the robot segment, `n` the unit vector from the obstacle's
//! closest point to `p` and `J(p)` the position Jacobian of `p` (the derivative of the distance
//! of two segments is the derivative at the fixed closest-point parameters, by the envelope
//! theorem). Quadratic rather than `1/d`: it is finite at and beyond contact (a penetrating
//! pair still gets a bounded push out), and its magnitude is set by `eps_coll` alone.

use nalgebra::Vector3;
use touchplan_kinematics::{LinkFrames, LinkRef};

use crate::types::JointVector;

/// Which joint-limit cost (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointLimitKind {
    /// Liegeois' normalised squared distance to mid-range.
    MidRange,
    /// A barrier that grows to infinity at the limits.
    Barrier,
}

/// The joint-limit cost `l_lim` over fixed-capacity joint vectors.
#[derive(Clone, Copy, Debug)]
pub struct JointLimitCost {
    kind: JointLimitKind,
    lower: JointVector,
    upper: JointVector,
    /// 1 for joints with a finite, positive range, else 0.
    active: JointVector,
    /// The chain's dof: `active` is 0 from here on.
    dof: usize,
}

impl JointLimitCost {
    /// From the limit vectors of a chain (`lower`/`upper`, entries `>= dof` ignored).
    pub fn new(kind: JointLimitKind, lower: &JointVector, upper: &JointVector, dof: usize) -> Self {
        let active = JointVector::from_fn(|i, _| {
            let ok = i < dof && lower[i].is_finite() && upper[i].is_finite() && upper[i] > lower[i];
            if ok { 1.0 } else { 0.0 }
        });
        Self {
            kind,
            lower: lower.component_mul(&active),
            upper: upper.component_mul(&active),
            active,
            dof: dof.min(crate::types::MAX_JOINTS),
        }
    }

    /// `l_lim(q)`, the joint-limit term of `H = eps_lim l_lim + eps_coll l_coll`, eq. (9).
    pub fn value(&self, q: &JointVector) -> f64 {
        let mut sum = 0.0;
        for i in 0..q.len() {
            if self.active[i] == 0.0 {
                continue;
            }
            let (lo, hi) = (self.lower[i], self.upper[i]);
            let range = hi - lo;
            sum += match self.kind {
                JointLimitKind::MidRange => {
                    let x = (q[i] - 0.5 * (lo + hi)) / range;
                    x * x
                }
                JointLimitKind::Barrier => {
                    let qi = q[i].clamp(lo + 1e-3 * range, hi - 1e-3 * range);
                    range * range / (4.0 * (hi - qi) * (qi - lo)) - 1.0
                }
            };
        }
        sum
    }

    /// `dl_lim/dq^T`: the joint-limit part of `dH/dq^T`, eq. (9) (weighted by `eps_lim`).
    /// Over the chain's dof only (zero beyond).
    pub fn gradient(&self, q: &JointVector) -> JointVector {
        let mut out = JointVector::zeros();
        for i in 0..self.dof {
            if self.active[i] == 0.0 {
                continue;
            }
            let (lo, hi) = (self.lower[i], self.upper[i]);
            let range = hi - lo;
            out[i] = match self.kind {
                JointLimitKind::MidRange => 2.0 * (q[i] - 0.5 * (lo + hi)) / (range * range),
                JointLimitKind::Barrier => {
                    let qi = q[i].clamp(lo + 1e-3 * range, hi - 1e-3 * range);
                    let (a, b) = (hi - qi, qi - lo);
                    range * range * (b - a) / (4.0 * a * a * b * b)
                }
            };
        }
        out
    }
}

/// A capsule: the segment `a..b` swept by a sphere of `radius` (a sphere if `a == b`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Capsule {
    /// Segment start.
    pub a: Vector3<f64>,
    /// Segment end.
    pub b: Vector3<f64>,
    /// Radius, m.
    pub radius: f64,
}

impl Capsule {
    /// A sphere.
    pub fn sphere(center: Vector3<f64>, radius: f64) -> Self {
        Self {
            a: center,
            b: center,
            radius,
        }
    }
}

/// Closest points of two segments `p1..q1` and `p2..q2` (Ericson, Real-Time Collision
/// Detection, 5.1.9): returns the parameters `(s, t)` in `[0, 1]` and the points.
pub fn closest_points_segments(
    p1: &Vector3<f64>,
    q1: &Vector3<f64>,
    p2: &Vector3<f64>,
    q2: &Vector3<f64>,
) -> (f64, f64, Vector3<f64>, Vector3<f64>) {
    const EPS: f64 = 1e-15;
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.dot(&d1);
    let e = d2.dot(&d2);
    let f = d2.dot(&r);
    let (s, t);
    if a <= EPS && e <= EPS {
        s = 0.0;
        t = 0.0;
    } else if a <= EPS {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(&r);
        if e <= EPS {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > EPS * a * e {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    (s, t, p1 + d1 * s, p2 + d2 * t)
}

/// A robot collision body: a capsule on a link (segment in the link's frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotBody {
    /// The link frame the segment is given in.
    pub link: LinkRef,
    /// Segment (and radius) in that frame.
    pub capsule: Capsule,
}

/// Capacity for robot bodies and for obstacles in [`CollisionCost`].
pub const MAX_BODIES: usize = 16;

/// The collision-avoidance cost `l_coll` between robot bodies and scene obstacles.
#[derive(Clone, Copy, Debug)]
pub struct CollisionCost {
    bodies: [Option<RobotBody>; MAX_BODIES],
    obstacles: [Option<Capsule>; MAX_BODIES],
    d_act: f64,
}

/// Why a collision cost could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CostError {
    /// More bodies or obstacles than [`MAX_BODIES`].
    #[error("more than {MAX_BODIES} {0}")]
    Capacity(&'static str),
}

impl CollisionCost {
    /// Pairs every body with every obstacle; `d_act > 0` is the activation distance in m.
    pub fn new(bodies: &[RobotBody], obstacles: &[Capsule], d_act: f64) -> Result<Self, CostError> {
        if bodies.len() > MAX_BODIES {
            return Err(CostError::Capacity("robot bodies"));
        }
        if obstacles.len() > MAX_BODIES {
            return Err(CostError::Capacity("obstacles"));
        }
        let mut out = Self {
            bodies: [None; MAX_BODIES],
            obstacles: [None; MAX_BODIES],
            d_act,
        };
        for (slot, b) in out.bodies.iter_mut().zip(bodies) {
            *slot = Some(*b);
        }
        for (slot, o) in out.obstacles.iter_mut().zip(obstacles) {
            *slot = Some(*o);
        }
        Ok(out)
    }

    /// True if there is at least one pair.
    pub fn is_empty(&self) -> bool {
        self.bodies[0].is_none() || self.obstacles[0].is_none()
    }

    /// The smallest clearance of any pair (surface distance, negative when penetrating), or
    /// `+inf` without pairs.
    pub fn min_clearance(&self, frames: &LinkFrames) -> f64 {
        let mut best = f64::INFINITY;
        self.for_each_pair(frames, |d, _, _, _| best = best.min(d));
        best
    }

    /// `l_coll` at the configuration of `frames`, the collision term of eq. (9).
    pub fn value(&self, frames: &LinkFrames) -> f64 {
        let mut sum = 0.0;
        self.for_each_pair(frames, |d, _, _, _| {
            if d < self.d_act {
                let x = (self.d_act - d) / self.d_act;
                sum += 0.5 * x * x;
            }
        });
        sum
    }

    /// `dl_coll/dq^T` at the configuration of `frames`: the collision part of `dH/dq^T`,
    /// eq. (9) (weighted by `eps_coll`).
    pub fn gradient(&self, frames: &LinkFrames) -> JointVector {
        let mut grad = JointVector::zeros();
        self.for_each_pair(frames, |d, body, p_local, n| {
            if d < self.d_act {
                let j = frames.jacobian(&body.link, &p_local);
                let dl_dd = -(self.d_act - d) / (self.d_act * self.d_act);
                grad += j.transpose() * (n * dl_dd);
            }
        });
        grad
    }

    /// Calls `f(clearance, body, closest point on the body in its link frame, unit normal from
    /// the obstacle to the body)` for every pair.
    fn for_each_pair<F: FnMut(f64, &RobotBody, Vector3<f64>, Vector3<f64>)>(
        &self,
        frames: &LinkFrames,
        mut f: F,
    ) {
        for body in self.bodies.iter().flatten() {
            let a = frames.point(&body.link, &body.capsule.a);
            let b = frames.point(&body.link, &body.capsule.b);
            for obs in self.obstacles.iter().flatten() {
                let (s, _, p, o) = closest_points_segments(&a, &b, &obs.a, &obs.b);
                let delta = p - o;
                let dist = delta.norm();
                let n = if dist > 1e-12 {
                    delta / dist
                } else {
                    Vector3::zeros()
                };
                let clearance = dist - body.capsule.radius - obs.radius;
                let p_local = body.capsule.a + (body.capsule.b - body.capsule.a) * s;
                f(clearance, body, p_local, n);
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::testutil::Lcg;

    fn limits() -> (JointVector, JointVector) {
        let mut lo = JointVector::zeros();
        let mut hi = JointVector::zeros();
        for i in 0..9 {
            lo[i] = -1.0 - 0.1 * i as f64;
            hi[i] = 2.0 + 0.05 * i as f64;
        }
        lo[0] = 0.0;
        hi[0] = 1.0;
        lo[4] = f64::NEG_INFINITY; // a continuous joint
        hi[4] = f64::INFINITY;
        (lo, hi)
    }

    #[test]
    fn joint_limit_gradients_match_finite_differences() {
        let (lo, hi) = limits();
        let mut rng = Lcg::new(11);
        for kind in [JointLimitKind::MidRange, JointLimitKind::Barrier] {
            let cost = JointLimitCost::new(kind, &lo, &hi, 9);
            for _ in 0..20 {
                let q = JointVector::from_fn(|i, _| {
                    if i < 9 && lo[i].is_finite() {
                        lo[i] + (hi[i] - lo[i]) * rng.uniform(0.05, 0.95)
                    } else {
                        0.3
                    }
                });
                let g = cost.gradient(&q);
                for i in 0..crate::types::MAX_JOINTS {
                    let h = 1e-6;
                    let mut qp = q;
                    qp[i] += h;
                    let mut qm = q;
                    qm[i] -= h;
                    let fd = (cost.value(&qp) - cost.value(&qm)) / (2.0 * h);
                    assert!(
                        (fd - g[i]).abs() < 1e-5 * (1.0 + g[i].abs()),
                        "{kind:?} joint {i}: {fd} vs {}",
                        g[i]
                    );
                }
                assert_eq!(g[4], 0.0, "continuous joint");
                assert_eq!(g[9], 0.0, "inactive joint");
            }
        }
    }

    #[test]
    fn barrier_grows_at_the_limits_and_stays_finite_beyond() {
        let (lo, hi) = limits();
        let cost = JointLimitCost::new(JointLimitKind::Barrier, &lo, &hi, 9);
        let mut q = JointVector::zeros();
        for i in 0..9 {
            q[i] = if lo[i].is_finite() {
                0.5 * (lo[i] + hi[i])
            } else {
                0.0
            };
        }
        assert!(cost.value(&q).abs() < 1e-12);
        q[1] = hi[1] - 1e-2;
        let near = cost.gradient(&q)[1];
        assert!(near > 10.0, "pushes back from the upper limit: {near}");
        q[1] = hi[1] + 1.0;
        let beyond = cost.gradient(&q)[1];
        assert!(beyond.is_finite() && beyond > 0.0);
    }

    #[test]
    fn segment_distance_matches_brute_force() {
        let mut rng = Lcg::new(3);
        let mut v = || {
            Vector3::new(
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
            )
        };
        for k in 0..300 {
            let (p1, mut q1, p2, mut q2) = (v(), v(), v(), v());
            if k % 10 == 0 {
                q1 = p1; // point vs segment
            }
            if k % 7 == 0 {
                q2 = p2 + (q1 - p1) * 0.5; // parallel
            }
            let (_, _, a, b) = closest_points_segments(&p1, &q1, &p2, &q2);
            let d = (a - b).norm();
            let mut best = f64::INFINITY;
            let n = 200;
            for i in 0..=n {
                for j in 0..=n {
                    let s = i as f64 / n as f64;
                    let t = j as f64 / n as f64;
                    best = best.min(((p1 + (q1 - p1) * s) - (p2 + (q2 - p2) * t)).norm());
                }
            }
            assert!(d <= best + 1e-12, "{d} > brute {best}");
            assert!(best - d < 1e-2, "{d} vs brute {best}");
        }
    }
}
