//! The elastic obstacle of the paper's experiment (Sec. V): a pretensioned vertical latex band,
//! stiffness c_p ~ 60 N/m horizontally at the contact point.
//!
//! # Model
//!
//! The band at rest is the vertical segment `B(t) = (x_b, y_b, t)`, `t` in `[z_min, z_max]`.
//! The cover is a cylinder of radius `r` around the module frame's x axis, `x` in `[-L, L]`.
//! Each step:
//!
//! 1. the closest points `c_a` (cover axis) and `c_b` (band at rest) of the two segments,
//!    `w = c_b - c_a`, split into its horizontal part `w_h` and vertical part `w_z`;
//! 2. the band is deflected horizontally, along the unit `u` (from the axis towards the band,
//!    horizontal), just far enough to lie on the cover's surface:
//!    `delta = sqrt(r^2 - w_z^2) - w_h . u`; contact while `delta > 0`;
//! 3. the band pushes the cover back, horizontally, frictionless:
//!    `F = -(c_p delta + d_p d(delta)/dt + F_0) u` (never pulling), at the contact point
//!    `p = c_b + delta u` on the cover's surface.
//!
//! The side `u` is remembered while in contact, so an axis pushed past the band's rest line
//! keeps stretching the band (`delta > r`) instead of the force flipping: the band wraps the
//! cover, it cannot pass through it. `d_p` (damping) and `F_0` (extra pretension force) are
//! optional, 0 by default.

use nalgebra::{Isometry3, Vector3};

use crate::config::{BandConfig, CoverShape};

/// The band's contact with the cover after a step.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct BandContact {
    /// The band touches the cover.
    pub active: bool,
    /// Horizontal deflection of the band at the contact point (m), 0 without contact.
    pub deflection: f64,
    /// Force of the band on the cover, world frame (N).
    pub force_world: Vector3<f64>,
    /// Contact point on the cover, world frame (m).
    pub point_world: Vector3<f64>,
    /// Force of the band on the cover, module frame (N).
    pub force_module: Vector3<f64>,
    /// Contact point, module frame (m).
    pub point_module: Vector3<f64>,
}

/// The band and its contact state.
#[derive(Clone, Copy, Debug)]
pub struct Band {
    config: BandConfig,
    radius: f64,
    half_length: f64,
    enabled: bool,
    /// Horizontal unit from the cover axis to the band while in contact.
    side: Option<Vector3<f64>>,
    contact: BandContact,
}

impl Band {
    /// A band from its configuration and the cover shape.
    pub fn new(config: &BandConfig, cover: &CoverShape) -> Self {
        Self {
            config: *config,
            radius: cover.radius_m,
            half_length: cover.half_length_m,
            enabled: config.enabled,
            side: None,
            contact: BandContact::default(),
        }
    }

    /// The obstacle is in the scene.
    pub fn enabled(&self) -> bool {
        self.enabled
    }

    /// Puts the obstacle in the scene or takes it out (and releases any contact).
    pub fn set_enabled(&mut self, on: bool) {
        self.enabled = on;
        if !on {
            self.side = None;
            self.contact = BandContact::default();
        }
    }

    /// The contact of the last step.
    pub fn contact(&self) -> &BandContact {
        &self.contact
    }

    /// One step of `dt` seconds with the module frame at `pose` (module -> world).
    pub fn step(&mut self, pose: &Isometry3<f64>, dt: f64) -> &BandContact {
        if !self.enabled {
            return &self.contact;
        }
        let c = &self.config;
        let axis = pose.rotation * Vector3::x();
        let o = pose.translation.vector;
        let p1 = o - axis * self.half_length;
        let d1 = axis * (2.0 * self.half_length);
        let p2 = Vector3::new(c.position[0], c.position[1], c.z_min);
        let d2 = Vector3::new(0.0, 0.0, c.z_max - c.z_min);
        let (s, t) = closest_params(&p1, &d1, &p2, &d2);
        let ca = p1 + d1 * s;
        let cb = p2 + d2 * t;
        let w = cb - ca;
        let wh = Vector3::new(w.x, w.y, 0.0);
        let r2 = self.radius * self.radius - w.z * w.z;
        let prev_deflection = self.contact.deflection;

        let u = match self.side {
            Some(prev) => {
                let n = wh.norm();
                if n > 1e-12 {
                    let u = wh / n;
                    if u.dot(&prev) >= 0.0 { u } else { -u }
                } else {
                    prev
                }
            }
            None => {
                if r2 <= 0.0 || wh.norm_squared() >= r2 {
                    self.contact = BandContact::default();
                    return &self.contact;
                }
                let n = wh.norm();
                if n > 1e-12 {
                    wh / n
                } else {
                    fallback_side(&axis)
                }
            }
        };
        let deflection = if r2 > 0.0 {
            r2.sqrt() - wh.dot(&u)
        } else {
            -wh.dot(&u)
        };
        if deflection <= 0.0 {
            self.side = None;
            self.contact = BandContact::default();
            return &self.contact;
        }
        let rate = if self.side.is_some() && dt > 0.0 {
            (deflection - prev_deflection) / dt
        } else {
            0.0
        };
        self.side = Some(u);
        let magnitude =
            (c.stiffness_n_per_m * deflection + c.damping_n_s_per_m * rate + c.pretension_n)
                .max(0.0);
        let force_world = -u * magnitude;
        let point_world = cb + u * deflection;
        self.contact = BandContact {
            active: true,
            deflection,
            force_world,
            point_world,
            force_module: pose.rotation.inverse_transform_vector(&force_world),
            point_module: pose.inverse_transform_point(&point_world.into()).coords,
        };
        &self.contact
    }
}

/// A horizontal unit perpendicular to `axis` (the band exactly on the axis).
fn fallback_side(axis: &Vector3<f64>) -> Vector3<f64> {
    let h = Vector3::new(-axis.y, axis.x, 0.0);
    let n = h.norm();
    if n > 1e-12 { h / n } else { Vector3::x() }
}

/// Parameters `(s, t)` in `[0, 1]^2` of the closest points of the segments `p1 + s d1` and
/// `p2 + t d2` (Ericson, Real-Time Collision Detection, 5.1.9); `d2` is non-zero.
pub fn closest_params(
    p1: &Vector3<f64>,
    d1: &Vector3<f64>,
    p2: &Vector3<f64>,
    d2: &Vector3<f64>,
) -> (f64, f64) {
    let r = p1 - p2;
    let a = d1.dot(d1);
    let e = d2.dot(d2);
    let f = d2.dot(&r);
    if a <= 1e-18 {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = d1.dot(&r);
    let b = d1.dot(d2);
    let denom = a * e - b * b;
    let mut s = if denom > 1e-18 {
        ((b * f - c * e) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn band() -> Band {
        let cfg = BandConfig {
            enabled: true,
            position: [0.5, 0.0],
            z_min: 0.0,
            z_max: 2.0,
            stiffness_n_per_m: 60.0,
            damping_n_s_per_m: 0.0,
            pretension_n: 0.0,
        };
        Band::new(&cfg, &CoverShape::default())
    }

    /// Cover axis along world y at height 1, centre at x.
    fn pose_at(x: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x, 0.0, 1.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        )
    }

    #[test]
    fn no_contact_when_apart() {
        let mut b = band();
        assert!(!b.step(&pose_at(0.3), 1e-3).active);
    }

    #[test]
    fn force_is_stiffness_times_deflection() {
        let mut b = band();
        // Axis 0.02 m before the band: deflection r - 0.02 = 0.03 m.
        let c = *b.step(&pose_at(0.48), 1e-3);
        assert!(c.active);
        assert!((c.deflection - 0.03).abs() < 1e-12);
        assert!((c.force_world - Vector3::new(-60.0 * 0.03, 0.0, 0.0)).norm() < 1e-9);
        assert!((c.point_world - Vector3::new(0.53, 0.0, 1.0)).norm() < 1e-12);
        // Module frame: x is world y, y is world -x.
        assert!((c.force_module - Vector3::new(0.0, 1.8, 0.0)).norm() < 1e-9);
        assert!((c.point_module.norm() - 0.05).abs() < 1e-12);
    }

    #[test]
    fn pushed_past_the_rest_line_keeps_stretching() {
        let mut b = band();
        let mut x = 0.46;
        let mut last = 0.0;
        while x < 0.6 {
            let c = *b.step(&pose_at(x), 1e-3);
            assert!(c.active, "at {x}");
            assert!(c.deflection > last);
            assert!(c.force_world.x < 0.0);
            last = c.deflection;
            x += 0.01;
        }
        // Back out: contact ends once the cover leaves the band.
        assert!(!b.step(&pose_at(0.3), 1e-3).active);
    }

    #[test]
    fn above_the_band_no_contact() {
        let mut b = band();
        let mut p = pose_at(0.5);
        p.translation.vector.z = 2.2;
        assert!(!b.step(&p, 1e-3).active);
    }

    #[test]
    fn disabled_band_never_touches() {
        let mut b = band();
        b.set_enabled(false);
        assert!(!b.step(&pose_at(0.5), 1e-3).active);
    }
}
