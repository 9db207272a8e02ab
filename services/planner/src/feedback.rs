//! The feedback-linearising contact controller, eqs. (30)-(34), with the extensions of
//! section IV-E that live in its state (continuous feedforward, integral transition, `k -> 0`
//! guard).
//!
//! # Target dynamics and control law
//!
//! The target dynamics are the linear second-order system (30)
//!
//! ```text
//! Xi_ddot = -(2d/T) Xi_dot - (1/T^2) Xi
//! ```
//!
//! Integrated once with `F_p = Xi` and equated with the force dynamics (29), with only one of
//! the three inputs left (`k` is `k_n`, `k_t` or `k_j` of eqs. (25)-(27)), this gives the
//! control law (31) of the nullspace controller and its task-space and joint-space analogues:
//!
//! ```text
//! u = (1/k) x_dot_p,d,eff - 2d/(T c k) F_p - 1/(T^2 c k) F_int,   F_int = int F_p dt   (31)
//! ```
//!
//! This module computes the *contact-space velocity demand* `r = k u`
//! ([`ContactController::demand`]) and leaves the division by `k` to the caller, who knows which
//! space the demand is realised in. The division uses [`guarded_reciprocal`]:
//! `1/k ~ k / (k^2 + k_min^2)`, exact for `k >> k_min` and going smoothly to zero instead of
//! infinity when the space has no authority along the force (`k -> 0`, section IV-E.3).
//!
//! # Extensions held here
//!
//! * **Continuous feedforward** (IV-E.1): the direction of the last contact is stored and, in
//!   [`Feedforward::Continuous`], the feedforward term keeps acting without contact; a new
//!   contact overwrites the stored direction. Only movements *against* the obstacle are
//!   compensated. With `F_hat_p` pointing from the obstacle into the cover (see
//!   [`crate::framework`]), a planned contact-point velocity `x_dot_p,d,eff < 0` moves into the
//!   obstacle; that part is cancelled (`x_ff = min(x_dot_p,d,eff, 0)`), a planned motion away
//!   from the obstacle (`> 0`) is left alone.
//! * **Integral transition** (IV-E.2, eqs. (32)-(34)): while in contact `F_int` integrates
//!   `F_p`; at the contact -> no-contact transition `t_t` the value (32) is kept and then
//!   decays with `F_int_dot = -F_int / T_t` (33), evaluated exactly per step as
//!   `F_int *= exp(-dt / T_t)`. The output keeps following (31) with `F_p = 0`, so it is
//!   continuous. `T_t` is fixed, or from the contact-point velocity at the transition (34):
//!   `T_t = d_t / v` with `v = F_hat_p^T J_p q_dot` (the speed away from the obstacle). The paper
//!   writes `max{d_t / v; T_t,max}`; since `T_t,max` is named and used as an upper bound, and a
//!   `max` would make `T_t >= T_t,max` always, we read it as `min{d_t / v, T_t,max}`, with
//!   `T_t = T_t,max` when `v <= 0` (standing still or moving towards the obstacle: the division
//!   is guarded) and a lower bound `T_t,min`.
//!
//! # Example
//!
//! ```
//! use touchplan_planner::feedback::{ContactController, ControllerSettings};
//! use nalgebra::Vector3;
//!
//! let mut ctl = ContactController::new(ControllerSettings::default());
//! let f = Vector3::new(5.0, 0.0, 0.0); // 5 N pushing the cover along +x
//! ctl.observe(Some(&f));
//! ctl.integrate(0.0, 1e-3);
//! // no planned motion: the demand moves the contact point away (-r > 0 along +x)
//! let r = ctl.demand(0.0);
//! assert!(r < 0.0);
//! ```

use nalgebra::Vector3;

/// Parameters of the target dynamics, eq. (30), and the assumed contact stiffness of (28).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SecondOrder {
    /// Contact stiffness `c` in N/m (design parameter, eq. (28)).
    pub c: f64,
    /// Time constant `T` in s.
    pub t: f64,
    /// Damping factor `d`.
    pub d: f64,
}

impl Default for SecondOrder {
    /// The paper's section V values: `c = 60 N/m`, `T = 0.1837 s`, `d = 0.1633`.
    fn default() -> Self {
        Self {
            c: 60.0,
            t: 0.1837,
            d: 0.1633,
        }
    }
}

impl SecondOrder {
    /// The contact-space velocity demand `r = k u` of eq. (31):
    /// `r = x_ff - 2d/(T c) F_p - 1/(T^2 c) F_int`.
    pub fn demand(&self, x_ff: f64, force: f64, f_int: f64) -> f64 {
        x_ff - 2.0 * self.d / (self.t * self.c) * force - f_int / (self.t * self.t * self.c)
    }

    /// The analytic force of eq. (30) from `F(0) = f0`, `F_int(0) = 0` (so
    /// `F_dot(0) = -2d/T f0`), valid while the contact lasts. For the tests and for tuning.
    pub fn free_response(&self, f0: f64, t: f64) -> f64 {
        let w = 1.0 / self.t;
        let z = self.d;
        if z < 1.0 {
            let wd = w * (1.0 - z * z).sqrt();
            (-z * w * t).exp() * f0 * ((wd * t).cos() - z * w / wd * (wd * t).sin())
        } else if z == 1.0 {
            (-w * t).exp() * f0 * (1.0 - w * t)
        } else {
            let s = (z * z - 1.0).sqrt();
            let (l1, l2) = (-w * (z - s), -w * (z + s));
            // F = a e^{l1 t} + b e^{l2 t}, a + b = f0, a l1 + b l2 = -2 z w f0
            let b = (-2.0 * z * w * f0 - l1 * f0) / (l2 - l1);
            let a = f0 - b;
            a * (l1 * t).exp() + b * (l2 * t).exp()
        }
    }
}

/// `1/k` guarded against `k -> 0`: `k / (k^2 + k_min^2)` (sign kept, bounded by `1/(2 k_min)`).
pub fn guarded_reciprocal(k: f64, k_min: f64) -> f64 {
    if k_min <= 0.0 {
        return if k != 0.0 { 1.0 / k } else { 0.0 };
    }
    k / (k * k + k_min * k_min)
}

/// When the feedforward term of (31) acts (section IV-E.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Feedforward {
    /// No feedforward term.
    Off,
    /// Only while in contact (the plain law (31)).
    ContactOnly,
    /// Also without contact, along the stored direction of the last contact (IV-E.1).
    Continuous,
}

/// How the integrator decays after a contact ends (section IV-E.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Transition {
    /// No transition handling: the integrator keeps its value (32) (constant output).
    Hold,
    /// A fixed time constant `T_t` (time-dependent decrease).
    Fixed {
        /// `T_t` in s.
        t_t: f64,
    },
    /// `T_t` from the contact-point velocity at the transition, eq. (34).
    Distance {
        /// Distance `d_t` in m to reach from the obstacle.
        d_t: f64,
        /// Upper bound `T_t,max` in s.
        t_max: f64,
        /// Lower bound in s (guards a very fast release).
        t_min: f64,
    },
}

impl Transition {
    /// `T_t` for a contact-point velocity `v` (m/s, positive away from the obstacle).
    pub fn time_constant(&self, v: f64) -> f64 {
        match *self {
            Transition::Hold => f64::INFINITY,
            Transition::Fixed { t_t } => t_t,
            Transition::Distance { d_t, t_max, t_min } => {
                if v > 0.0 && v.is_finite() {
                    (d_t / v).clamp(t_min, t_max)
                } else {
                    t_max
                }
            }
        }
    }
}

/// Settings of one [`ContactController`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerSettings {
    /// Target dynamics, eq. (30).
    pub dynamics: SecondOrder,
    /// Feedforward variant.
    pub feedforward: Feedforward,
    /// Integral transition.
    pub transition: Transition,
}

impl Default for ControllerSettings {
    /// The paper's experiment: continuous feedforward, distance-based transition with
    /// `d_t = 0.05 m`, `T_t,max = 1 s`.
    fn default() -> Self {
        Self {
            dynamics: SecondOrder::default(),
            feedforward: Feedforward::Continuous,
            transition: Transition::Distance {
                d_t: 0.05,
                t_max: 1.0,
                t_min: 0.01,
            },
        }
    }
}

/// The contact state seen by a controller in one cycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Never in contact since the last reset: nothing to do.
    Idle,
    /// In contact; `new` on the first cycle of a contact.
    Contact {
        /// First cycle of this contact (the stored direction was reset).
        new: bool,
    },
    /// First cycle without contact after a contact: `T_t` is chosen now.
    Released,
    /// Without contact, after a contact (integrator decaying, feedforward memory).
    Free,
}

/// One controller instance (one per contact link, section IV-F): the integrator `F_int`, the
/// stored contact direction and the contact state machine.
#[derive(Clone, Copy, Debug)]
pub struct ContactController {
    settings: ControllerSettings,
    f_int: f64,
    force: f64,
    direction: Option<Vector3<f64>>,
    phase: Phase,
    t_t: f64,
}

impl ContactController {
    /// A controller at rest.
    pub fn new(settings: ControllerSettings) -> Self {
        Self {
            settings,
            f_int: 0.0,
            force: 0.0,
            direction: None,
            phase: Phase::Idle,
            t_t: 0.0,
        }
    }

    /// Forgets everything (integrator, stored direction).
    pub fn reset(&mut self) {
        *self = Self::new(self.settings);
    }

    /// Sets the stiffness `c` of eq. (28) used by [`Self::demand`] (e.g. an online estimate);
    /// a non-finite or non-positive value is ignored.
    pub fn set_stiffness(&mut self, c: f64) {
        if c.is_finite() && c > 0.0 {
            self.settings.dynamics.c = c;
        }
    }

    /// The settings.
    pub fn settings(&self) -> &ControllerSettings {
        &self.settings
    }

    /// Takes this cycle's contact force `F_p` (world frame, after the threshold, eq. (35));
    /// `None` (stale data) or a zero force take the no-contact path. In contact it stores the
    /// contact direction `F_hat_p = F_p / |F_p|`, eq. (16) ([`Self::direction`]). Returns the
    /// new phase.
    pub fn observe(&mut self, force: Option<&Vector3<f64>>) -> Phase {
        let magnitude = force.map_or(0.0, |f| f.norm());
        let was_contact = matches!(self.phase, Phase::Contact { .. });
        if magnitude > 0.0 && magnitude.is_finite() {
            if let Some(f) = force {
                self.direction = Some(f / magnitude);
            }
            self.force = magnitude;
            self.phase = Phase::Contact { new: !was_contact };
        } else {
            self.force = 0.0;
            self.phase = match self.phase {
                Phase::Idle => Phase::Idle,
                Phase::Contact { .. } => Phase::Released,
                Phase::Released | Phase::Free => Phase::Free,
            };
        }
        self.phase
    }

    /// The direction to project on this cycle: the current `F_hat_p` in contact, the stored one
    /// after a contact, `None` before the first contact.
    pub fn direction(&self) -> Option<Vector3<f64>> {
        self.direction
    }

    /// Advances the integrator by `dt`. `v_contact = F_hat_p^T J_p q_dot` is the contact-point
    /// velocity (m/s, positive away from the obstacle), used by eq. (34) at the transition.
    pub fn integrate(&mut self, v_contact: f64, dt: f64) {
        match self.phase {
            Phase::Idle => {}
            Phase::Contact { .. } => self.f_int += self.force * dt, // eq. (32)
            Phase::Released | Phase::Free => {
                if self.phase == Phase::Released {
                    self.t_t = self.settings.transition.time_constant(v_contact); // eq. (34)
                }
                if self.t_t.is_finite() && self.t_t > 0.0 {
                    self.f_int *= (-dt / self.t_t).exp(); // eq. (33)
                }
            }
        }
    }

    /// The contact-space velocity demand `r = k u` of eq. (31) for this cycle, given the
    /// planned contact-point velocity `x_dot_p,d,eff` (eq. (24)) along [`Self::direction`].
    pub fn demand(&self, x_dot_d_eff: f64) -> f64 {
        let ff_active = match self.phase {
            Phase::Idle => return 0.0,
            Phase::Contact { .. } => self.settings.feedforward != Feedforward::Off,
            Phase::Released | Phase::Free => self.settings.feedforward == Feedforward::Continuous,
        };
        let x_ff = if ff_active { x_dot_d_eff.min(0.0) } else { 0.0 };
        self.settings.dynamics.demand(x_ff, self.force, self.f_int)
    }

    /// The phase of the last [`Self::observe`].
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The force magnitude `|F_p|` of the last observation (0 without contact).
    pub fn force(&self) -> f64 {
        self.force
    }

    /// The integrator value `F_int` in N s.
    pub fn integral(&self) -> f64 {
        self.f_int
    }

    /// The transition time constant `T_t` chosen at the last release (0 before).
    pub fn transition_time(&self) -> f64 {
        self.t_t
    }

    /// Whether the controller has any output to give this cycle.
    pub fn is_active(&self) -> bool {
        self.phase != Phase::Idle
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn ctl(ff: Feedforward, transition: Transition) -> ContactController {
        ContactController::new(ControllerSettings {
            dynamics: SecondOrder::default(),
            feedforward: ff,
            transition,
        })
    }

    #[test]
    fn feedback_linearised_loop_follows_the_analytic_response() {
        // The scalar plant (29) with only u: F_dot = -c x_dot + c k u, u = r / k.
        let dyn2 = SecondOrder::default();
        let mut c = ctl(Feedforward::ContactOnly, Transition::Hold);
        let dt = 1e-4;
        let mut f = 10.0;
        let mut worst: f64 = 0.0;
        for k in 0..3000 {
            let t = k as f64 * dt;
            if f <= 0.0 {
                break;
            }
            worst = worst.max((f - dyn2.free_response(10.0, t)).abs());
            c.observe(Some(&Vector3::new(0.0, f, 0.0)));
            c.integrate(0.0, dt);
            let x_dot = -0.02; // the plan pushes into the obstacle; the feedforward cancels it
            let r = c.demand(x_dot);
            let f_dot = -dyn2.c * x_dot + dyn2.c * r; // k u = r
            f += f_dot * dt;
        }
        assert!(worst < 0.02, "max deviation {worst} N");
    }

    #[test]
    fn free_response_solves_the_ode() {
        for d in [0.1633, 1.0, 2.0] {
            let s = SecondOrder { c: 60.0, t: 0.2, d };
            let h = 1e-4;
            for t in [0.05, 0.3, 0.7] {
                let f = s.free_response(3.0, t);
                let fd = (s.free_response(3.0, t + h) - s.free_response(3.0, t - h)) / (2.0 * h);
                let fdd =
                    (s.free_response(3.0, t + h) - 2.0 * f + s.free_response(3.0, t - h)) / (h * h);
                let res = fdd + 2.0 * d / s.t * fd + f / (s.t * s.t);
                assert!(res.abs() < 1e-3, "d = {d}: residual {res}");
            }
            let d0 = (s.free_response(3.0, h) - s.free_response(3.0, 0.0)) / h;
            assert!((d0 + 2.0 * d / s.t * 3.0).abs() < 0.05 * 3.0 / s.t);
        }
    }

    #[test]
    fn feedforward_only_against_the_obstacle() {
        let mut c = ctl(Feedforward::Continuous, Transition::Hold);
        c.observe(Some(&Vector3::new(3.0, 0.0, 0.0)));
        let base = c.demand(0.0);
        // planned motion into the obstacle (x_dot < 0) is cancelled ...
        assert!((c.demand(-0.1) - base - (-0.1)).abs() < 1e-15);
        // ... motion away from it is not touched
        assert_eq!(c.demand(0.1), base);
    }

    #[test]
    fn continuous_feedforward_persists_and_resets_on_new_contact() {
        let mut c = ctl(Feedforward::Continuous, Transition::Fixed { t_t: 0.1 });
        assert_eq!(c.demand(-1.0), 0.0, "idle before any contact");
        c.observe(Some(&Vector3::new(3.0, 0.0, 0.0)));
        c.observe(None);
        assert_eq!(c.phase(), Phase::Released);
        assert_eq!(c.direction(), Some(Vector3::x()));
        assert_eq!(c.demand(-0.5), -0.5, "feedforward without contact");
        assert_eq!(c.demand(0.5), 0.0);
        c.observe(Some(&Vector3::new(0.0, 0.0, 2.0)));
        assert_eq!(c.phase(), Phase::Contact { new: true });
        assert_eq!(
            c.direction(),
            Some(Vector3::z()),
            "new contact resets the direction"
        );

        let mut plain = ctl(Feedforward::ContactOnly, Transition::Fixed { t_t: 0.1 });
        plain.observe(Some(&Vector3::new(3.0, 0.0, 0.0)));
        plain.observe(Some(&Vector3::zeros()));
        assert_eq!(plain.demand(-0.5), 0.0, "no feedforward without contact");
    }

    #[test]
    fn integral_transition_is_continuous_and_decays() {
        let mut c = ctl(
            Feedforward::ContactOnly,
            Transition::Distance {
                d_t: 0.05,
                t_max: 1.0,
                t_min: 0.01,
            },
        );
        let dt = 1e-3;
        let mut prev: Option<f64> = None;
        let mut max_step: f64 = 0.0;
        // force ramps down continuously to zero, then stays zero
        for k in 0..3000 {
            let f = (5.0 - 5.0 * k as f64 / 1000.0).max(0.0);
            c.observe(Some(&Vector3::new(0.0, f, 0.0)));
            c.integrate(0.1, dt); // moving away at 0.1 m/s
            let r = c.demand(0.0);
            if let Some(p) = prev {
                max_step = max_step.max((r - p).abs());
            }
            prev = Some(r);
        }
        assert!(
            (c.transition_time() - 0.5).abs() < 1e-12,
            "T_t = d_t / v = 0.5 s"
        );
        // the output moves by at most one step's worth of the P, I and decay terms; resetting
        // the integrator at the release instead would jump by F_int / (T^2 c) = 1.2 m/s
        let t2c = 0.1837 * 0.1837 * 60.0;
        let bound =
            2.0 * 0.1633 / (0.1837 * 60.0) * 0.005 + 5.0 * dt / t2c + 2.5 * (dt / 0.5) / t2c;
        assert!(
            max_step < 1.5 * bound,
            "largest step {max_step} (bound {bound})"
        );
        assert!(2.5 / t2c > 100.0 * bound);
        // two seconds after release the integral decayed by e^-4
        let f_int_release = 5.0 * 1.0 / 2.0;
        assert!((c.integral() - f_int_release * (-2.0f64 / 0.5).exp()).abs() < 0.01);
    }

    #[test]
    fn transition_time_constant_guards() {
        let t = Transition::Distance {
            d_t: 0.05,
            t_max: 1.0,
            t_min: 0.01,
        };
        assert_eq!(t.time_constant(0.0), 1.0);
        assert_eq!(t.time_constant(-0.3), 1.0);
        assert_eq!(t.time_constant(0.01), 1.0);
        assert_eq!(t.time_constant(f64::NAN), 1.0);
        assert!((t.time_constant(0.25) - 0.2).abs() < 1e-15);
        assert_eq!(t.time_constant(1e3), 0.01);
        assert_eq!(Transition::Fixed { t_t: 0.3 }.time_constant(5.0), 0.3);
    }

    #[test]
    fn guarded_reciprocal_is_bounded_and_exact_far_from_zero() {
        assert!((guarded_reciprocal(1.0, 1e-3) - 1.0).abs() < 1e-6);
        assert!((guarded_reciprocal(-2.0, 1e-3) + 0.5).abs() < 1e-6);
        assert_eq!(guarded_reciprocal(0.0, 1e-3), 0.0);
        for k in [1e-9, 1e-6, 1e-4, 1e-3, 1e-2] {
            assert!(guarded_reciprocal(k, 1e-3) <= 1.0 / 2e-3 + 1e-9);
        }
    }
}
