//! [`Planner::step`]: one 1 kHz cycle (see the module docs of [`crate::planner`]).

use nalgebra::Vector3;

use super::*;
use crate::config::ControllerKind;
use crate::extensions::nullspace_scale;
use crate::feedback::guarded_reciprocal;
use crate::framework::{ContactProjection, SystemInputs, joint_velocity};
use crate::gradient::add_elastic_gradient;
use crate::rmrc::{Resolved, drift_compensated};
use crate::types::{JointVector, MAX_CONTACTS};

/// Slot-local results carried from the first to the second pass of a step.
#[derive(Clone, Copy)]
struct Pending {
    projection: ContactProjection,
    u_n: f64,
    /// The stiffness `c` used this cycle.
    c: f64,
}

impl Planner {
    /// One planner cycle (no allocation). Starts from `input.q` if [`Self::start_from`] was not
    /// called. A bad input or a numerical failure commands zero velocity and names the
    /// [`Fault`]; the state is left as it was.
    pub fn step(&mut self, input: &PlannerInput) -> PlannerOutput {
        let s = self.settings;
        let nan3 = Vector3::from_element(f64::NAN);
        let dof = self.dof;
        if (0..dof).any(|i| !input.q[i].is_finite() || !input.q_dot[i].is_finite()) {
            return self.fault_output(Fault::BadJointState, nan3);
        }
        if !(input.dt > 0.0 && input.dt <= s.max_dt) {
            return self.fault_output(Fault::BadDt, nan3);
        }
        if !self.started {
            self.start_from(&input.q, &input.q_dot);
        }
        let dt = input.dt;
        let q = input.q.component_mul(&self.mask);
        let q_dot_meas = input.q_dot.component_mul(&self.mask);

        let frames = self.chain.forward(&q);
        let (w, j_w) = frames.point_jacobian(&self.chain.tip(), &Vector3::zeros());
        let resolved = match Resolved::new(&j_w, &self.w_inv, &s.damping) {
            Ok(r) => r,
            Err(_) => return self.fault_output(Fault::Singular, w),
        };
        let saved_clock = self.trajectory.clock();
        let saved_controllers = self.controllers;
        self.trajectory.advance(dt);
        let desired = self.trajectory.sample();
        let w_dot_eff = drift_compensated(&desired.velocity, &desired.position, &w, s.beta); // eq. (8)
        let q_task = resolved.apply_pinv(&w_dot_eff);

        // eq. (9): secondary costs
        let mut grad = JointVector::zeros();
        if s.eps_lim > 0.0 {
            grad += self.joint_limits.gradient(&q) * s.eps_lim;
        }
        if s.eps_coll > 0.0 && !self.collision.is_empty() {
            grad += self.collision.gradient(&frames) * s.eps_coll;
        }

        let feedback = !matches!(s.kind, ControllerKind::Baseline | ControllerKind::Gradient);
        let mut reports = [ContactReport::default(); MAX_CONTACTS];
        let mut pending: [Option<Pending>; MAX_CONTACTS] = [None; MAX_CONTACTS];
        let mut contact_forces: [Option<Vector3<f64>>; MAX_CONTACTS] = [None; MAX_CONTACTS];
        let mut inputs = SystemInputs::default();
        let (mut active, mut stale) = (0u8, 0u8);

        for i in 0..MAX_CONTACTS {
            let c = &input.contacts[i];
            let report = &mut reports[i];
            report.state = c.state;
            let point = match c.sensor_point {
                Some(p) if self.sensor_point[i] && p.iter().all(|v| v.is_finite()) => p,
                _ => c.point,
            };
            let f_p = match c.state {
                ContactState::Fresh => {
                    self.last_link[i] = Some((c.link, point));
                    let sensed = c.sensor_point.filter(|p| p.iter().all(|v| v.is_finite()));
                    self.estimate_point[i] = Some((c.link, sensed.unwrap_or(c.point)));
                    if c.force.iter().all(|x| x.is_finite()) {
                        Some(c.force)
                    } else {
                        None
                    }
                }
                ContactState::Stale => {
                    self.last_link[i] = Some((c.link, point));
                    stale += 1;
                    None
                }
                ContactState::Absent => None,
            };
            let force = f_p.map_or(0.0, |f| f.norm());
            report.force = force;
            if force > 0.0 {
                active += 1;
                contact_forces[i] = f_p;
            }
            let Some((link, point)) = self.last_link[i] else {
                continue;
            };
            if s.kind == ControllerKind::Gradient {
                if let Some(f) = f_p.filter(|_| force > 0.0) {
                    let j_p = frames.jacobian(&link, &point);
                    add_elastic_gradient(&mut grad, &j_p, &f, s.eps_e); // eq. (14)
                }
                continue;
            }
            if !feedback {
                continue;
            }
            let c_used = if s.stiffness_for_gains {
                self.estimators[i].stiffness().unwrap_or(s.design_c)
            } else {
                s.design_c
            };
            report.stiffness_used = c_used;
            let ctl = &mut self.controllers[i];
            ctl.set_stiffness(c_used);
            report.phase = ctl.observe(f_p.as_ref());
            let Some(dir) = ctl.direction() else {
                continue;
            };
            let j_p = frames.jacobian(&link, &point);
            let p = ContactProjection::new(&resolved, &j_w, &j_p, &dir, &q_task);
            ctl.integrate(p.contact_velocity(&q_dot_meas), dt);
            let demand = ctl.demand(p.x_dot_d_eff); // eq. (31) times k
            report.x_dot_d_eff = p.x_dot_d_eff;
            report.k_n = p.k_n;
            report.k_t = p.k_t;
            report.k_j = p.k_j;
            report.nullspace_authority = if p.k_j > 0.0 { p.k_n / p.k_j } else { 0.0 };
            report.f_int = ctl.integral();
            report.t_t = ctl.transition_time();
            let mut u_n = 0.0;
            match s.kind {
                ControllerKind::Nullspace | ControllerKind::Combined => {
                    u_n = demand * guarded_reciprocal(p.k_n, s.k_min);
                    inputs.u_n_q += p.g * u_n; // eqs. (18), (22)
                }
                ControllerKind::Taskspace => {
                    let u_t = demand * guarded_reciprocal(p.k_t, s.k_min);
                    inputs.u_t_w += p.jw_g * u_t; // eqs. (20), (22)
                    report.u_t = u_t;
                }
                ControllerKind::Jointspace => {
                    let u_j = demand * guarded_reciprocal(p.k_j, s.k_min);
                    inputs.u_j_q += p.g * u_j; // eqs. (19), (22)
                    report.u_j = u_j;
                }
                ControllerKind::Baseline | ControllerKind::Gradient => {}
            }
            pending[i] = Some(Pending {
                projection: p,
                u_n,
                c: c_used,
            });
        }

        // IV-E.3: nullspace velocity limitation, whole vector scaled, direction kept
        let mut scale = 1.0;
        if s.limiter && matches!(s.kind, ControllerKind::Nullspace | ControllerKind::Combined) {
            scale = nullspace_scale(&resolved.project(&inputs.u_n_q), &s.limits_n);
        }
        inputs.u_n_q *= scale;
        for (report, p) in reports.iter_mut().zip(pending.iter()) {
            if let Some(p) = p {
                report.u_n = p.u_n * scale;
            }
        }
        // the combined controller (crate::combined): the task space holds the force at the
        // limit where the (limited, guarded) nullspace input cannot, within the deviation bound
        // A slot without fresh data holds its last input: letting go of the relaxation for a
        // stale sample would push the cover back into the obstacle.
        let (mut task_relaxed, mut relax_scale) = (false, 1.0);
        let mut relax = [Vector3::zeros(); MAX_CONTACTS];
        if s.kind == ControllerKind::Combined {
            let mut u_t_w = Vector3::zeros();
            for (i, (report, p)) in reports.iter_mut().zip(pending.iter()).enumerate() {
                if report.state == ContactState::Stale {
                    relax[i] = self.relax_hold[i];
                } else if let Some(p) = p {
                    let delivered = p.projection.k_n * p.u_n * scale; // k_n u_n, eq. (23)
                    let x_rest = p.projection.x_dot_d_eff - delivered;
                    let r_t = s.relax.demand(report.force, p.c, x_rest);
                    let u_t = r_t * guarded_reciprocal(p.projection.k_t, s.k_min);
                    relax[i] = p.projection.jw_g * u_t; // eqs. (20), (22)
                    report.u_t = u_t;
                }
                u_t_w += relax[i];
            }
            let (bounded, k) = s.relax.bound(&u_t_w, s.beta);
            if k < 1.0 {
                for (report, r) in reports.iter_mut().zip(relax.iter_mut()) {
                    report.u_t *= k;
                    *r *= k;
                }
            }
            relax_scale = k;
            task_relaxed = bounded.norm_squared() > 0.0;
            inputs.u_t_w += bounded;
        }
        inputs.alpha_grad_h = grad * s.alpha;

        // eq. (15)
        let mut q_dot = joint_velocity(&resolved, &w_dot_eff, &inputs).component_mul(&self.mask);
        let mut velocity_scale = 1.0;
        if s.scale_velocity {
            for i in 0..dof {
                let (v, m) = (q_dot[i].abs(), s.max_velocity[i]);
                if m > 0.0 && v > m {
                    velocity_scale = f64::min(velocity_scale, m / v);
                }
            }
            q_dot *= velocity_scale;
        }
        if !q_dot.iter().all(|x| x.is_finite()) {
            self.trajectory.restore_clock(saved_clock);
            self.controllers = saved_controllers;
            self.last_q_dot = JointVector::zeros();
            return self.fault_output(Fault::NotFinite, w);
        }
        self.q_cmd += q_dot * dt;
        self.last_q_dot = q_dot;
        self.relax_hold = relax;
        // the online stiffness estimate (crate::stiffness): the displacement of the cover point
        // in contact (the module's, eq. (7), where reported) since the last cycle
        let previous = self
            .last_q
            .filter(|_| self.estimate_point.iter().any(Option::is_some))
            .map(|q0| self.chain.forward(&q0));
        for (i, report) in reports.iter_mut().enumerate() {
            let (Some((link, point)), Some(prev)) = (self.estimate_point[i], previous.as_ref())
            else {
                continue;
            };
            let d = frames.point(&link, &point) - prev.point(&link, &point);
            self.estimators[i].update(&d, contact_forces[i].as_ref(), dt);
            report.stiffness = self.estimators[i].stiffness();
        }
        self.last_q = Some(q);
        PlannerOutput {
            q_dot,
            q_cmd: self.q_cmd,
            w_d: desired.position,
            w,
            status: PlannerStatus {
                mode: s.kind,
                task_error: (desired.position - w).norm(),
                active_contacts: active,
                stale_contacts: stale,
                contacts: reports,
                limiter_active: scale < 1.0,
                limiter_scale: scale,
                velocity_scale,
                task_relaxed,
                relax_scale,
                manipulability: resolved.manipulability(),
                damping: resolved.lambda_sq(),
                trajectory_done: self.trajectory.is_done(),
                fault: None,
            },
        }
    }
}
