//! [`Planner::step`]: one 1 kHz cycle (see the module docs of [`crate::planner`]).

use nalgebra::Vector3;
use touchplan_kinematics::LinkRef;

use super::*;
use crate::config::ControllerKind;
use crate::extensions::nullspace_scale;
use crate::feedback::guarded_reciprocal;
use crate::framework::{ContactProjection, SystemInputs, joint_velocity};
use crate::rmrc::{Resolved, drift_compensated};
use crate::types::{JointVector, MAX_CONTACTS};

/// Slot-local results carried from the first to the second pass of a step.
#[derive(Clone, Copy)]
struct Pending {
    /// The parts of the slot's [`ContactProjection`] the second pass uses (not all of it:
    /// three joint vectors fewer to copy).
    projection: Projected,
    u_n: f64,
    /// The stiffness `c` used this cycle.
    c: f64,
}

/// What the second pass of a step needs of a slot's [`ContactProjection`].
#[derive(Clone, Copy)]
struct Projected {
    k_n: f64,
    k_t: f64,
    x_dot_d_eff: f64,
    jw_g: Vector3<f64>,
}

/// The first `n` entries of `v` are finite (one test, not a branch per entry).
#[inline]
fn all_finite(v: &JointVector, n: usize) -> bool {
    !v.iter().take(n).fold(false, |bad, x| bad | !x.is_finite())
}

/// A point fixed on a link (the link, the point in its frame) and where it is in the world.
pub(super) type WorldPoint = (LinkRef, Vector3<f64>, Vector3<f64>);

/// The world position of `point` on `link` if `known` is that point.
#[inline]
fn same_point(
    known: &Option<WorldPoint>,
    link: &LinkRef,
    point: &Vector3<f64>,
) -> Option<Vector3<f64>> {
    known.and_then(|(l, p, w)| (l == *link && p == *point).then_some(w))
}

impl Planner {
    /// One planner cycle (no allocation). Starts from `input.q` if [`Self::start_from`] was not
    /// called. A bad input or a numerical failure commands zero velocity and names the
    /// [`Fault`]; the state is left as it was.
    pub fn step(&mut self, input: &PlannerInput) -> PlannerOutput {
        let s = self.settings;
        let nan3 = Vector3::from_element(f64::NAN);
        let dof = self.dof;
        if !(all_finite(&input.q, dof) && all_finite(&input.q_dot, dof)) {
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

        // into the buffer not holding the last cycle's frames (no 2 KiB copy, and those frames
        // stay for the stiffness estimate below)
        let cur = self.current;
        self.chain.forward_into(&q, &mut self.frames[cur]);
        let frames = &self.frames[cur];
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
            grad += self.collision.gradient(frames) * s.eps_coll;
        }

        let feedback = !matches!(s.kind, ControllerKind::Baseline | ControllerKind::Gradient);
        let mut reports = [ContactReport::default(); MAX_CONTACTS];
        let mut pending: [Option<Pending>; MAX_CONTACTS] = [None; MAX_CONTACTS];
        let mut contact_forces: [Option<Vector3<f64>>; MAX_CONTACTS] = [None; MAX_CONTACTS];
        // per slot, a contact point computed this cycle: (link, point in its frame, world)
        let mut world: [Option<WorldPoint>; MAX_CONTACTS] = [None; MAX_CONTACTS];
        let mut inputs = SystemInputs::default();
        let mut n_u = JointVector::zeros();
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
            // |F_p| from the input itself: through the `Option` it was a store-forwarding stall
            let force = if f_p.is_some() { c.force.norm() } else { 0.0 };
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
                    // eq. (14) as in crate::gradient::add_elastic_gradient, J_p^T without J_p
                    let (r_p, jt_f) =
                        frames.point_jacobian_transpose_mul(&link, &point, &(f * s.eps_e));
                    world[i] = Some((link, point, r_p));
                    grad -= jt_f;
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
            // g = J_p^T F_hat_p over the joints before the contact link, without J_p
            let (r_p, g) = frames.point_jacobian_transpose_mul(&link, &point, &dir);
            world[i] = Some((link, point, r_p));
            let p = ContactProjection::from_g(&resolved, &j_w, &g, &dir, &q_task);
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
                    n_u += p.n_g * u_n; // N_w u_n,q, by linearity from N_w g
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
                projection: Projected {
                    k_n: p.k_n,
                    k_t: p.k_t,
                    x_dot_d_eff: p.x_dot_d_eff,
                    jw_g: p.jw_g,
                },
                u_n,
                c: c_used,
            });
        }

        // IV-E.3: nullspace velocity limitation, whole vector scaled, direction kept
        let mut scale = 1.0;
        if s.limiter && matches!(s.kind, ControllerKind::Nullspace | ControllerKind::Combined) {
            scale = nullspace_scale(&n_u, &s.limits_n);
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
        if !all_finite(&q_dot, dof) {
            self.trajectory.restore_clock(saved_clock);
            self.controllers = saved_controllers;
            self.last_q_dot = JointVector::zeros();
            return self.fault_output(Fault::NotFinite, w);
        }
        self.q_cmd += q_dot * dt;
        self.last_q_dot = q_dot;
        self.relax_hold = relax;
        // the online stiffness estimate (crate::stiffness): the displacement of the cover point
        // in contact (the module's, eq. (7), where reported) since the last cycle; the frames
        // at the last cycle's `q` are still in the other buffer (`last_q` is `Some` only then)
        // (or the point itself, kept from then when it is the same point of the same link)
        let previous = self.last_q.map(|_| &self.frames[1 - cur]);
        let mut kept = [None; MAX_CONTACTS];
        for (i, report) in reports.iter_mut().enumerate() {
            let Some((link, point)) = self.estimate_point[i] else {
                continue;
            };
            let now =
                same_point(&world[i], &link, &point).unwrap_or_else(|| frames.point(&link, &point));
            kept[i] = Some((link, point, now));
            let Some(prev) = previous else {
                continue;
            };
            let before = same_point(&self.estimate_world[i], &link, &point)
                .unwrap_or_else(|| prev.point(&link, &point));
            self.estimators[i].update(&(now - before), contact_forces[i].as_ref(), dt);
            report.stiffness = self.estimators[i].stiffness();
        }
        self.estimate_world = kept;
        self.last_q = Some(q);
        self.current = 1 - cur;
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
