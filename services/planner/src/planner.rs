//! [`Planner`]: one cycle of the tactile-feedback planner, built once from a [`Chain`] and a
//! [`PlannerConfig`], stepped at 1 kHz without allocation.
//!
//! A step: forward kinematics at the measured `q`, the tip Jacobian `J_w`, the desired state
//! from the [`Trajectory`], drift compensation and `J_w#` (eq. (8)), the secondary-cost gradient
//! (eq. (9)), per contact slot the contact force `F_p` (after the filter stage's threshold,
//! eq. (35)), the contact Jacobian `J_p` and the selected
//! controller (gradient (14), or the feedback law (31) in nullspace / task space / joint space /
//! combined, with the extensions of IV-E), the nullspace velocity limitation, eq. (15), output
//! guards and the integrated position command `q_cmd`.
//!
//! ```
//! use std::path::Path;
//! use touchplan_kinematics::Chain;
//! use touchplan_planner::{ContactState, Planner, PlannerConfig};
//! use nalgebra::Vector3;
//!
//! let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/robot/crops9.urdf");
//! let chain = Chain::from_urdf_file(&urdf, "base_link", "tool0").expect("model");
//! let q0 = chain.mid_configuration();
//! let mut planner = Planner::new(chain, &PlannerConfig::default()).expect("config fits model");
//! planner.start_from(&q0, &Default::default());
//!
//! let mut input = planner.input_template();    // dt = 1 ms, contact slots from the config
//! input.q = q0;
//! input.contacts[0].state = ContactState::Fresh;
//! // F_p in the world frame: F_sen = 6 N through the filter stage's eq. (35), F_th = 2 N
//! input.contacts[0].force = touchplan_filter::threshold(Vector3::new(0.0, 6.0, 0.0), 2.0);
//! let out = planner.step(&input);
//! assert!(out.status.fault.is_none());
//! assert_eq!(out.status.active_contacts, 1);
//! assert!((out.status.contacts[0].force - 4.0).abs() < 1e-12); // 6 N - F_th
//! ```

use nalgebra::{Isometry3, Vector3};
use touchplan_kinematics::{Chain, JointKind, LinkRef};

use crate::combined::Relaxation;
use crate::config::{ControllerKind, PlannerConfig};
use crate::costs::{Capsule, CollisionCost, CostError, JointLimitCost, RobotBody};
use crate::extensions::nullspace_scale;
use crate::feedback::{ContactController, Phase, guarded_reciprocal};
use crate::framework::{ContactProjection, SystemInputs, joint_velocity};
use crate::gradient::add_elastic_gradient;
use crate::rmrc::{Damping, Resolved, drift_compensated};
use crate::stiffness::StiffnessEstimator;
use crate::trajectory::{Sample, Timing, Trajectory, TrajectoryError};
use crate::types::{JointVector, MAX_CONTACTS, active_mask};

/// Freshness of one contact input.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ContactState {
    /// The slot is unused this cycle (no data at all).
    #[default]
    Absent,
    /// New data this cycle.
    Fresh,
    /// The data is old (the sensor stage missed its deadline): no new force is used; the
    /// controller takes its no-contact path (feedforward memory, integral transition).
    Stale,
}

/// One contact input (one tactile module / contact link).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactInput {
    /// The link frame carrying the contact.
    pub link: LinkRef,
    /// Contact point `r_p` in that frame.
    pub point: Vector3<f64>,
    /// The force on the cover in the WORLD frame: `F_p`, the contact force after the force
    /// threshold of eq. (35), which the filter stage applies (`touchplan_filter::threshold`;
    /// `F_p = F_sen` where it is configured off). Used as given.
    pub force: Vector3<f64>,
    /// The contact point the tactile module reports this cycle, in the link frame (eq. (7) on
    /// the cover where it resolves it, else its fixed point); `None`: not reported. Used by the
    /// stiffness estimate, and instead of `point` where `[[contacts]] point_from_sensor`.
    pub sensor_point: Option<Vector3<f64>>,
    /// Freshness.
    pub state: ContactState,
}

impl Default for ContactInput {
    fn default() -> Self {
        Self {
            link: LinkRef::base(Isometry3::identity()),
            point: Vector3::zeros(),
            force: Vector3::zeros(),
            sensor_point: None,
            state: ContactState::Absent,
        }
    }
}

/// Everything one step needs from outside.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlannerInput {
    /// Time since the last step, s.
    pub dt: f64,
    /// Measured joint positions (entries `>= dof` ignored).
    pub q: JointVector,
    /// Measured joint velocities (used for `T_t` of eq. (34)); pass the last command if the
    /// drives give none.
    pub q_dot: JointVector,
    /// Contact inputs, one per slot.
    pub contacts: [ContactInput; MAX_CONTACTS],
}

impl Default for PlannerInput {
    fn default() -> Self {
        Self {
            dt: 1e-3,
            q: JointVector::zeros(),
            q_dot: JointVector::zeros(),
            contacts: [ContactInput::default(); MAX_CONTACTS],
        }
    }
}

/// Why a step commanded zero velocity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fault {
    /// `dt` not in `(0, safety.max_dt]`.
    BadDt,
    /// A non-finite joint position or velocity in the input.
    BadJointState,
    /// The pseudoinverse could not be formed (singular without damping).
    Singular,
    /// The computed command was not finite.
    NotFinite,
}

/// Per-slot diagnostics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactReport {
    /// Input freshness.
    pub state: ContactState,
    /// Controller phase (feedback controllers; `Idle` otherwise).
    pub phase: Phase,
    /// `|F_p|` after the threshold, N (0 if stale/absent).
    pub force: f64,
    /// `x_dot_p,d,eff`, eq. (24), m/s.
    pub x_dot_d_eff: f64,
    /// `k_n`, eq. (25).
    pub k_n: f64,
    /// `k_t`, eq. (26).
    pub k_t: f64,
    /// `k_j`, eq. (27).
    pub k_j: f64,
    /// Scalar nullspace input `u_n` (after the limiter), eq. (31).
    pub u_n: f64,
    /// Scalar task-space input `u_t`.
    pub u_t: f64,
    /// Scalar joint-space input `u_j`.
    pub u_j: f64,
    /// Integrator `F_int`, N s.
    pub f_int: f64,
    /// `T_t` chosen at the last release, s.
    pub t_t: f64,
    /// `k_n / k_j`: the share of the contact point's mobility along the force that the
    /// nullspace has (0: none, eqs. (25), (27); feedback controllers).
    pub nullspace_authority: f64,
    /// The online stiffness estimate of this contact, N/m, when valid ([`crate::stiffness`]).
    pub stiffness: Option<f64>,
    /// The stiffness `c` the controller used this cycle (eq. (31)), N/m.
    pub stiffness_used: f64,
}

impl Default for ContactReport {
    fn default() -> Self {
        Self {
            state: ContactState::Absent,
            phase: Phase::Idle,
            force: 0.0,
            x_dot_d_eff: 0.0,
            k_n: 0.0,
            k_t: 0.0,
            k_j: 0.0,
            u_n: 0.0,
            u_t: 0.0,
            u_j: 0.0,
            f_int: 0.0,
            t_t: 0.0,
            nullspace_authority: 0.0,
            stiffness: None,
            stiffness_used: 0.0,
        }
    }
}

/// Diagnostics of one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlannerStatus {
    /// The controller that ran.
    pub mode: ControllerKind,
    /// `|w_d - w|`, m.
    pub task_error: f64,
    /// Number of slots in contact (force above the threshold).
    pub active_contacts: u8,
    /// Number of slots with stale data.
    pub stale_contacts: u8,
    /// Per-slot details.
    pub contacts: [ContactReport; MAX_CONTACTS],
    /// The nullspace velocity limitation scaled this step.
    pub limiter_active: bool,
    /// Its factor (1 = not limited).
    pub limiter_scale: f64,
    /// The factor applied to the whole command for the joint velocity limits (1 = none).
    pub velocity_scale: f64,
    /// The combined controller relaxes the path this cycle (a task-space input is applied).
    pub task_relaxed: bool,
    /// The factor the combined controller's task-space input was scaled by for the deviation
    /// bound (1 = not scaled).
    pub relax_scale: f64,
    /// Manipulability `sqrt(det(J W^-1 J^T))` of the tip (cheap; the smallest singular value
    /// is in [`Resolved::sigma_min`]).
    pub manipulability: f64,
    /// DLS damping `lambda^2` in effect.
    pub damping: f64,
    /// The trajectory has reached its last waypoint.
    pub trajectory_done: bool,
    /// Set when the step commanded zero velocity.
    pub fault: Option<Fault>,
}

/// The result of one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlannerOutput {
    /// Commanded joint velocity (zero beyond `dof`).
    pub q_dot: JointVector,
    /// Integrated joint position command `q_cmd += q_dot dt`.
    pub q_cmd: JointVector,
    /// Desired end-effector position `w_d`.
    pub w_d: Vector3<f64>,
    /// Measured end-effector position `w`.
    pub w: Vector3<f64>,
    /// Diagnostics.
    pub status: PlannerStatus,
}

/// Why a planner could not be built from a chain and a config.
#[derive(Debug, thiserror::Error)]
pub enum PlannerError {
    /// A name in the config is not in the model.
    #[error("{key}: {what} {name:?} is not in the robot model")]
    UnknownName {
        /// Dotted config key.
        key: String,
        /// "joint" or "link".
        what: &'static str,
        /// The name.
        name: String,
    },
    /// The config's ranges are invalid.
    #[error("{0}: {1}")]
    Invalid(String, String),
    /// Too many collision bodies/obstacles.
    #[error(transparent)]
    Cost(#[from] CostError),
    /// The configured trajectory was refused.
    #[error("trajectory: {0}")]
    Trajectory(#[from] TrajectoryError),
}

#[derive(Clone, Copy, Debug)]
struct Settings {
    kind: ControllerKind,
    beta: f64,
    alpha: f64,
    damping: Damping,
    eps_lim: f64,
    eps_coll: f64,
    eps_e: f64,
    k_min: f64,
    limiter: bool,
    limits_n: JointVector,
    relax: Relaxation,
    design_c: f64,
    stiffness_for_gains: bool,
    scale_velocity: bool,
    max_velocity: JointVector,
    max_dt: f64,
    max_speed: f64,
    max_accel: f64,
}

/// Slot-local results carried from the first to the second pass of a step.
#[derive(Clone, Copy)]
struct Pending {
    projection: ContactProjection,
    u_n: f64,
    /// The stiffness `c` used this cycle.
    c: f64,
}

/// The planner (see the module docs).
#[derive(Clone)]
pub struct Planner {
    chain: Chain,
    settings: Settings,
    dof: usize,
    mask: JointVector,
    w_inv: JointVector,
    joint_limits: JointLimitCost,
    collision: CollisionCost,
    controllers: [ContactController; MAX_CONTACTS],
    estimators: [StiffnessEstimator; MAX_CONTACTS],
    slots: [Option<(LinkRef, Vector3<f64>)>; MAX_CONTACTS],
    sensor_point: [bool; MAX_CONTACTS],
    last_link: [Option<(LinkRef, Vector3<f64>)>; MAX_CONTACTS],
    /// Per slot, the cover point the stiffness estimate follows (link, point in its frame).
    estimate_point: [Option<(LinkRef, Vector3<f64>)>; MAX_CONTACTS],
    last_q: Option<JointVector>,
    /// Per slot, the combined controller's task-space input of the last cycle (held while the
    /// slot's data are stale).
    relax_hold: [Vector3<f64>; MAX_CONTACTS],
    trajectory: Trajectory,
    waypoints: [Vector3<f64>; crate::trajectory::MAX_SEGMENTS],
    durations: [f64; crate::trajectory::MAX_SEGMENTS],
    waypoint_count: usize,
    explicit_durations: bool,
    q_cmd: JointVector,
    last_q_dot: JointVector,
    started: bool,
}

impl Planner {
    /// Builds the planner; resolves joint and link names of the config against the model.
    pub fn new(chain: Chain, config: &PlannerConfig) -> Result<Self, PlannerError> {
        config
            .validate()
            .map_err(|(k, r)| PlannerError::Invalid(k, r))?;
        let dof = chain.dof();
        let mask = active_mask(dof);
        let mut w_inv = mask;
        for (name, w) in &config.rmrc.weights {
            let i = chain
                .joint_index(name)
                .ok_or_else(|| PlannerError::UnknownName {
                    key: format!("rmrc.weights.{name}"),
                    what: "joint",
                    name: name.clone(),
                })?;
            w_inv[i] = 1.0 / w;
        }
        let link = |key: String, name: &str| {
            chain.link(name).ok_or_else(|| PlannerError::UnknownName {
                key,
                what: "link",
                name: name.to_string(),
            })
        };
        let mut bodies = Vec::with_capacity(config.costs.bodies.len());
        for (i, b) in config.costs.bodies.iter().enumerate() {
            let a = Vector3::from(b.a);
            bodies.push(RobotBody {
                link: link(format!("costs.bodies[{i}].link"), &b.link)?,
                capsule: Capsule {
                    a,
                    b: b.b.map_or(a, Vector3::from),
                    radius: b.radius,
                },
            });
        }
        let mut obstacles = Vec::new();
        for s in &config.scene.spheres {
            obstacles.push(Capsule::sphere(Vector3::from(s.center), s.radius));
        }
        for c in &config.scene.capsules {
            obstacles.push(Capsule {
                a: Vector3::from(c.a),
                b: Vector3::from(c.b),
                radius: c.radius,
            });
        }
        let collision = CollisionCost::new(&bodies, &obstacles, config.costs.activation_distance)?;
        let mut slots = [None; MAX_CONTACTS];
        let mut sensor_point = [false; MAX_CONTACTS];
        for (i, c) in config.contacts.iter().enumerate() {
            sensor_point[i] = c.point_from_sensor;
            slots[i] = Some((
                link(format!("contacts[{i}].link"), &c.link)?,
                Vector3::from(c.point),
            ));
        }
        let mut limits_n = JointVector::zeros();
        let mut max_velocity = JointVector::zeros();
        for (i, j) in chain.joints().iter().enumerate().take(dof) {
            limits_n[i] = match j.kind {
                JointKind::Prismatic => config.limiter.prismatic,
                JointKind::Revolute => config.limiter.revolute,
            };
            max_velocity[i] = j.max_velocity;
        }
        let joint_limits = JointLimitCost::new(
            config.costs.joint_limit.into(),
            chain.lower_limits(),
            chain.upper_limits(),
            dof,
        );
        let tr = &config.trajectory;
        let mut waypoints = [Vector3::zeros(); crate::trajectory::MAX_SEGMENTS];
        let mut durations = [0.0; crate::trajectory::MAX_SEGMENTS];
        for (i, w) in tr.waypoints.iter().enumerate() {
            waypoints[i] = Vector3::from(*w);
        }
        for (i, d) in tr.durations.iter().enumerate() {
            durations[i] = *d;
        }
        let settings = Settings {
            kind: config.controller,
            beta: config.rmrc.beta,
            alpha: config.rmrc.alpha,
            damping: config.damping(),
            eps_lim: config.costs.epsilon_lim,
            eps_coll: config.costs.epsilon_coll,
            eps_e: config.contact.epsilon_e,
            k_min: config.contact.k_min,
            limiter: config.limiter.enabled,
            limits_n,
            relax: config.combined.relaxation(),
            design_c: config.contact.stiffness,
            stiffness_for_gains: config.stiffness.use_for_gains,
            scale_velocity: config.safety.scale_to_velocity_limits,
            max_velocity,
            max_dt: config.safety.max_dt,
            max_speed: tr.max_speed,
            max_accel: tr.max_accel,
        };
        let position_filter = config.stiffness.filter_spec().design().map_err(|e| {
            PlannerError::Invalid(format!("stiffness.filter_{}", e.parameter()), e.to_string())
        })?;
        let estimator = StiffnessEstimator::new(config.stiffness.settings(), position_filter);
        let start = chain
            .forward(&chain.mid_configuration())
            .point(&chain.tip(), &Vector3::zeros());
        let planner = Self {
            chain,
            settings,
            dof,
            mask,
            w_inv,
            joint_limits,
            collision,
            controllers: [ContactController::new(config.controller_settings()); MAX_CONTACTS],
            estimators: std::array::from_fn(|_| estimator.clone()),
            slots,
            sensor_point,
            last_link: [None; MAX_CONTACTS],
            estimate_point: [None; MAX_CONTACTS],
            last_q: None,
            relax_hold: [Vector3::zeros(); MAX_CONTACTS],
            trajectory: Trajectory::hold(start),
            waypoints,
            durations,
            waypoint_count: tr.waypoints.len(),
            explicit_durations: !tr.durations.is_empty(),
            q_cmd: JointVector::zeros(),
            last_q_dot: JointVector::zeros(),
            started: false,
        };
        // check the configured path once (it is re-planned from the start state later)
        let mut probe = planner.trajectory;
        planner.plan_configured(&mut probe)?;
        Ok(planner)
    }

    /// The robot model.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// The selected controller.
    pub fn mode(&self) -> ControllerKind {
        self.settings.kind
    }

    /// An input with `dt = 1 ms` and the configured contact slots filled in (state `Absent`):
    /// fill `q`, `q_dot` and per slot `force` and `state` each cycle.
    pub fn input_template(&self) -> PlannerInput {
        let mut input = PlannerInput::default();
        for (c, slot) in input.contacts.iter_mut().zip(self.slots.iter()) {
            if let Some((link, point)) = slot {
                c.link = *link;
                c.point = *point;
            }
        }
        input
    }

    /// (Re)starts from the current joint state: the desired task position becomes the current
    /// tip position (moving on with the current tip velocity and coming to rest smoothly, then
    /// the configured waypoints), integrators and stored contact directions are cleared and
    /// `q_cmd = q`. The first command continues the current motion instead of jumping.
    pub fn start_from(&mut self, q: &JointVector, q_dot: &JointVector) {
        let q = q.component_mul(&self.mask);
        let q_dot = if q_dot.iter().all(|x| x.is_finite()) {
            q_dot.component_mul(&self.mask)
        } else {
            JointVector::zeros()
        };
        let frames = self.chain.forward(&q);
        let (w, j_w) = frames.point_jacobian(&self.chain.tip(), &Vector3::zeros());
        let v = j_w * q_dot;
        self.trajectory = Trajectory::stop_from(w, v, self.settings.max_accel);
        let mut traj = self.trajectory;
        if self.plan_configured(&mut traj).is_ok() {
            self.trajectory = traj;
        }
        for c in &mut self.controllers {
            c.reset();
        }
        for e in &mut self.estimators {
            e.reset();
        }
        self.last_link = [None; MAX_CONTACTS];
        self.estimate_point = [None; MAX_CONTACTS];
        self.last_q = None;
        self.relax_hold = [Vector3::zeros(); MAX_CONTACTS];
        self.q_cmd = q;
        self.last_q_dot = q_dot;
        self.started = true;
    }

    fn plan_configured(&self, traj: &mut Trajectory) -> Result<(), TrajectoryError> {
        if self.waypoint_count == 0 {
            return Ok(());
        }
        let w = &self.waypoints[..self.waypoint_count];
        if self.explicit_durations {
            traj.replan(w, Timing::Durations(&self.durations[..self.waypoint_count]))
        } else {
            traj.replan(w, self.default_timing())
        }
    }

    fn default_timing(&self) -> Timing<'static> {
        Timing::Limits {
            max_speed: self.settings.max_speed,
            max_accel: self.settings.max_accel,
        }
    }

    /// Replaces the trajectory by a straight line to `goal` with the configured speed limits,
    /// starting from the current desired state (no jump).
    pub fn set_goal(&mut self, goal: Vector3<f64>) -> Result<(), TrajectoryError> {
        let timing = self.default_timing();
        self.trajectory.replan(&[goal], timing)
    }

    /// Replaces the trajectory by one through `waypoints`, starting from the current desired
    /// state (no jump).
    pub fn set_path(
        &mut self,
        waypoints: &[Vector3<f64>],
        timing: Timing<'_>,
    ) -> Result<(), TrajectoryError> {
        self.trajectory.replan(waypoints, timing)
    }

    /// The desired task-space state now.
    pub fn desired(&self) -> Sample {
        self.trajectory.sample()
    }

    /// The trajectory.
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// The integrated position command.
    pub fn q_cmd(&self) -> &JointVector {
        &self.q_cmd
    }

    /// The last commanded joint velocity (zero after a fault or before the first step).
    pub fn last_command(&self) -> &JointVector {
        &self.last_q_dot
    }

    /// Whether slot `slot` takes the contact point the tactile module reports
    /// (`ContactInput::sensor_point`) instead of `ContactInput::point`
    /// (`[[contacts]] point_from_sensor`).
    pub fn point_from_sensor(&self, slot: usize) -> bool {
        self.sensor_point.get(slot).copied().unwrap_or(false)
    }

    /// The online stiffness estimator of a slot (diagnostics).
    pub fn estimator(&self, slot: usize) -> Option<&StiffnessEstimator> {
        self.estimators.get(slot)
    }

    /// The contact controller of a slot (diagnostics).
    pub fn controller(&self, slot: usize) -> Option<&ContactController> {
        self.controllers.get(slot)
    }

    fn fault_output(&self, fault: Fault, w: Vector3<f64>) -> PlannerOutput {
        PlannerOutput {
            q_dot: JointVector::zeros(),
            q_cmd: self.q_cmd,
            w_d: self.trajectory.sample().position,
            w,
            status: PlannerStatus {
                mode: self.settings.kind,
                task_error: f64::NAN,
                active_contacts: 0,
                stale_contacts: 0,
                contacts: [ContactReport::default(); MAX_CONTACTS],
                limiter_active: false,
                limiter_scale: 1.0,
                velocity_scale: 0.0,
                task_relaxed: false,
                relax_scale: 1.0,
                manipulability: f64::NAN,
                damping: f64::NAN,
                trajectory_done: self.trajectory.is_done(),
                fault: Some(fault),
            },
        }
    }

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
