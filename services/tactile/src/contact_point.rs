//! Eq. (7): the contact point on the cover from the wrench, "calculated with raytracing methods
//! and the wrench axis" `x = r_hat + s F_sen`.
//!
//! A single force `F` applied at a point `p` of the cover gives the torque `tau = p x F` about O
//! (eq. (4)): its line of action is `r_hat + s F_hat` (eq. (5)), and `p` lies on it. For a convex
//! cover and a force that presses *into* the cover (every contact force does: `F_hat . n < 0`
//! with `n` the outward surface normal at `p`), `p` is where the line *enters* the cover: going
//! back along the line from `p` (direction `-F_hat`) leaves the solid at once, and by convexity
//! never comes back. So the contact point is the first intersection of the wrench axis with the
//! cover's surface in the direction of the force.
//!
//! # What the module cannot resolve
//!
//! The wrench (6 numbers) of a load fixes its point only when it *is* a single force on the
//! cover; the point is flagged unresolved ([`Unresolved`]) when
//!
//! - `|F|` is below `min_point_force_n` (the noise moves the axis by ~`delta tau / |F|`),
//! - the torque has a component along the force larger than `max_pitch_m |F|` (a wrench of
//!   pitch `tau . F_hat / |F|` != 0 is no single force: two contacts, a couple, a twist),
//! - the wrench axis misses the cover (e.g. two forces whose resultant runs beside it),
//! - the force at the entry point is more than `max_normal_angle_deg` from the inward normal
//!   (a grazing line: the entry point moves by `delta / tan(angle)` for a lateral error
//!   `delta`; a frictionless contact presses along the normal);
//!
//! and the caller flags a saturated reading (the wrench is then only a lower bound).
//!
//! Two forces on the cover whose resultant still is a single force through the cover (parallel
//! forces) give the point of that resultant: the paper aggregates the contacts of one link into
//! one resultant force anyway (Sec. IV-F).

use nalgebra::Vector3;

/// The cover's shape in the module frame, for eq. (7).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CoverGeometry {
    /// A cylinder around the module's x axis: radius, `x` in `[-half_length, half_length]`.
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Half length along x (m).
        half_length: f64,
    },
    /// A box centred at O with the module's axes.
    Box {
        /// Half extents along x, y, z (m).
        half: Vector3<f64>,
    },
}

/// Limits of [`cover_point`] (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointLimits {
    /// Smallest force (N).
    pub min_force: f64,
    /// Largest pitch `|tau . F_hat| / |F|` (m).
    pub max_pitch: f64,
    /// Cosine of the largest angle between the force and the inward normal.
    pub min_cos: f64,
}

/// Why a load's contact point is not resolved.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Unresolved {
    /// The force is too small (or not finite).
    #[error("force below the minimum")]
    SmallForce,
    /// The wrench is not a single force (pitch too large).
    #[error("the wrench is not a single force")]
    NotASingleForce,
    /// The line of action misses the cover.
    #[error("the line of action misses the cover")]
    MissesCover,
    /// The force is too far from the surface normal at the entry point (or pulls).
    #[error("the force grazes the cover")]
    Grazing,
}

/// `(s_in, s_out)` of the line `p + s d` inside the slab `|x| <= h` of one axis, or `None`.
fn slab(p: f64, d: f64, h: f64) -> Option<(f64, f64)> {
    if d.abs() < 1e-12 {
        return (p.abs() <= h).then_some((f64::NEG_INFINITY, f64::INFINITY));
    }
    let (a, b) = ((-h - p) / d, (h - p) / d);
    Some((a.min(b), a.max(b)))
}

impl CoverGeometry {
    /// The entry of the line `p + s d` (`d` unit) into the solid cover: the parameter `s` and
    /// the outward unit normal of the surface there; `None` if the line misses it.
    pub fn entry(&self, p: &Vector3<f64>, d: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        match *self {
            CoverGeometry::Cylinder {
                radius,
                half_length,
            } => {
                // |(p + s d)_yz|^2 <= r^2
                let a = d.y * d.y + d.z * d.z;
                let b = p.y * d.y + p.z * d.z;
                let c = p.y * p.y + p.z * p.z - radius * radius;
                let (r_in, r_out) = if a < 1e-12 {
                    if c > 0.0 {
                        return None;
                    }
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    let disc = b * b - a * c;
                    if disc < 0.0 {
                        return None;
                    }
                    let q = disc.sqrt();
                    ((-b - q) / a, (-b + q) / a)
                };
                let (x_in, x_out) = slab(p.x, d.x, half_length)?;
                let s_in = r_in.max(x_in);
                if s_in > r_out.min(x_out) || !s_in.is_finite() {
                    return None;
                }
                let x = p + d * s_in;
                let n = if r_in >= x_in {
                    Vector3::new(0.0, x.y, x.z) / radius
                } else {
                    Vector3::new(-d.x.signum(), 0.0, 0.0)
                };
                Some((s_in, n))
            }
            CoverGeometry::Box { half } => {
                let mut s_in = f64::NEG_INFINITY;
                let mut s_out = f64::INFINITY;
                let mut axis = 0;
                for k in 0..3 {
                    let (a, b) = slab(p[k], d[k], half[k])?;
                    if a > s_in {
                        s_in = a;
                        axis = k;
                    }
                    s_out = s_out.min(b);
                }
                if s_in > s_out || !s_in.is_finite() {
                    return None;
                }
                let mut n = Vector3::zeros();
                n[axis] = -d[axis].signum();
                Some((s_in, n))
            }
        }
    }

    /// Whether `x` lies on the surface (within `tol`), for tests and the simulator.
    pub fn on_surface(&self, x: &Vector3<f64>, tol: f64) -> bool {
        match *self {
            CoverGeometry::Cylinder {
                radius,
                half_length,
            } => {
                let r = (x.y * x.y + x.z * x.z).sqrt();
                let inside = r <= radius + tol && x.x.abs() <= half_length + tol;
                inside && ((r - radius).abs() <= tol || (x.x.abs() - half_length).abs() <= tol)
            }
            CoverGeometry::Box { half } => {
                let inside = (0..3).all(|k| x[k].abs() <= half[k] + tol);
                inside && (0..3).any(|k| (x[k].abs() - half[k]).abs() <= tol)
            }
        }
    }
}

/// Eq. (7): the contact point on `cover` of the load with force `force` and torque `torque`
/// about O (module frame), or why it is not resolved.
pub fn cover_point(
    force: &Vector3<f64>,
    torque: &Vector3<f64>,
    cover: &CoverGeometry,
    limits: &PointLimits,
) -> Result<Vector3<f64>, Unresolved> {
    let f = force.norm();
    if !(f.is_finite() && f >= limits.min_force && f > 0.0 && torque.iter().all(|x| x.is_finite()))
    {
        return Err(Unresolved::SmallForce);
    }
    let d = force / f;
    if torque.dot(&d).abs() > limits.max_pitch * f {
        return Err(Unresolved::NotASingleForce);
    }
    // eq. (5): the point of the axis closest to O (see crate::wrench::line_point)
    let r_hat = force.cross(torque) / (f * f);
    let (s, n) = cover.entry(&r_hat, &d).ok_or(Unresolved::MissesCover)?;
    if -d.dot(&n) < limits.min_cos {
        return Err(Unresolved::Grazing);
    }
    Ok(r_hat + d * s) // eq. (7)
}

#[cfg(test)]
mod tests {
    use super::*;

    const CYL: CoverGeometry = CoverGeometry::Cylinder {
        radius: 0.05,
        half_length: 0.10,
    };

    fn limits() -> PointLimits {
        PointLimits {
            min_force: 1.0,
            max_pitch: 0.005,
            min_cos: (60f64).to_radians().cos(),
        }
    }

    /// Exact loads (no noise): every point of the cylinder's side and caps, pressed along the
    /// inward normal and up to 45 degrees off it, comes back exactly.
    #[test]
    fn single_point_loads_come_back_exactly() {
        let mut worst: f64 = 0.0;
        let mut n = 0;
        for i in 0..21 {
            let x = -0.095 + 0.19 * f64::from(i) / 20.0;
            for j in 0..24 {
                let phi = std::f64::consts::TAU * f64::from(j) / 24.0;
                let p = Vector3::new(x, 0.05 * phi.cos(), 0.05 * phi.sin());
                let normal = Vector3::new(0.0, phi.cos(), phi.sin());
                for tilt in [0.0f64, 0.4, -0.7] {
                    let along = Vector3::new(1.0, 0.0, 0.0);
                    let d = -(normal * tilt.cos() + along * tilt.sin());
                    let force = d * 5.0;
                    let torque = p.cross(&force);
                    let got = cover_point(&force, &torque, &CYL, &limits()).expect("resolved");
                    worst = worst.max((got - p).norm());
                    n += 1;
                }
            }
        }
        // the caps
        for (y, z) in [(0.0, 0.0), (0.03, -0.02), (-0.04, 0.01)] {
            for sign in [-1.0, 1.0] {
                let p = Vector3::new(0.10 * sign, y, z);
                let force = Vector3::new(-sign * 4.0, 0.5, -0.3);
                let torque = p.cross(&force);
                let got = cover_point(&force, &torque, &CYL, &limits()).expect("resolved");
                worst = worst.max((got - p).norm());
                n += 1;
            }
        }
        assert!(worst < 1e-12, "{worst} m over {n} loads");
    }

    #[test]
    fn unresolvable_loads_are_flagged() {
        let l = limits();
        let p = Vector3::new(0.02, 0.0, 0.05);
        let f = Vector3::new(0.0, 0.0, -5.0);
        assert!(cover_point(&f, &p.cross(&f), &CYL, &l).is_ok());
        // too small
        let small = f * 0.1;
        assert_eq!(
            cover_point(&small, &p.cross(&small), &CYL, &l),
            Err(Unresolved::SmallForce)
        );
        // a couple on top: not a single force
        let twist = p.cross(&f) + Vector3::new(0.0, 0.0, 0.1);
        assert_eq!(
            cover_point(&f, &twist, &CYL, &l),
            Err(Unresolved::NotASingleForce)
        );
        // two opposite forces at the two ends: a pure couple around the y axis plus nothing
        let pa = Vector3::new(0.09, 0.0, 0.05);
        let pb = Vector3::new(-0.09, 0.0, -0.05);
        let fa = Vector3::new(0.0, 0.0, -5.0);
        let fb = Vector3::new(0.0, 0.0, 5.5);
        let (ft, tt) = (fa + fb, pa.cross(&fa) + pb.cross(&fb));
        assert_eq!(
            cover_point(&ft, &tt, &CYL, &l),
            Err(Unresolved::SmallForce),
            "0.5 N net"
        );
        // two non-parallel forces: the wrench has a pitch
        let fc = Vector3::new(0.0, -5.0, 0.0);
        let pc = Vector3::new(-0.09, 0.05, 0.0);
        let (ft, tt) = (fa + fc, pa.cross(&fa) + pc.cross(&fc));
        assert_eq!(
            cover_point(&ft, &tt, &CYL, &l),
            Err(Unresolved::NotASingleForce)
        );
        // a line beside the cover
        let q = Vector3::new(0.0, 0.2, 0.0);
        assert_eq!(
            cover_point(&f, &q.cross(&f), &CYL, &l),
            Err(Unresolved::MissesCover)
        );
        // grazing: along the surface tangent, 80 degrees off the normal
        let a = 80f64.to_radians();
        let g = Vector3::new(a.sin(), 0.0, -a.cos()) * 5.0;
        assert_eq!(
            cover_point(&g, &p.cross(&g), &CYL, &l),
            Err(Unresolved::Grazing)
        );
        // non-finite
        assert_eq!(
            cover_point(&Vector3::new(f64::NAN, 0.0, 0.0), &p, &CYL, &l),
            Err(Unresolved::SmallForce)
        );
    }

    #[test]
    fn box_covers() {
        let b = CoverGeometry::Box {
            half: Vector3::new(0.1, 0.05, 0.05),
        };
        for (p, f) in [
            (Vector3::new(0.03, 0.05, 0.01), Vector3::new(0.0, -3.0, 1.0)),
            (Vector3::new(-0.1, 0.02, -0.03), Vector3::new(6.0, 0.0, 0.0)),
            (Vector3::new(0.0, -0.04, -0.05), Vector3::new(1.0, 0.5, 4.0)),
        ] {
            let got = cover_point(&f, &p.cross(&f), &b, &limits()).expect("resolved");
            assert!((got - p).norm() < 1e-12, "{got:?} vs {p:?}");
            assert!(b.on_surface(&got, 1e-9));
        }
    }
}
