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

mod error;
mod io;
mod step;

pub use error::PlannerError;
pub use io::*;

use nalgebra::Vector3;
use touchplan_kinematics::{Chain, JointKind, LinkFrames, LinkRef};

use crate::combined::Relaxation;
use crate::config::{ControllerKind, PlannerConfig};
use crate::costs::{Capsule, CollisionCost, JointLimitCost, RobotBody};
use crate::feedback::ContactController;
use crate::rmrc::Damping;
use crate::stiffness::StiffnessEstimator;
use crate::trajectory::{Sample, Timing, Trajectory, TrajectoryError};
use crate::types::{JointVector, MAX_CONTACTS, active_mask};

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
    /// Forward kinematics of this cycle and of the last one (`frames[1 - current]` holds
    /// those at `last_q` while it is `Some`): a step computes FK once.
    frames: [LinkFrames; 2],
    /// Per slot, the stiffness estimate's point at `last_q` (link, point, world position).
    estimate_world: [Option<step::WorldPoint>; MAX_CONTACTS],
    /// The buffer the next step writes.
    current: usize,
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
            frames: [LinkFrames::default(); 2],
            estimate_world: [None; MAX_CONTACTS],
            current: 0,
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
}
