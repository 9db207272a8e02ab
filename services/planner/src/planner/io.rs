//! What one [`Planner`](super::Planner) step takes and gives: [`PlannerInput`] (joint state,
//! contacts) and [`PlannerOutput`] (velocity, command, [`PlannerStatus`]).

use nalgebra::{Isometry3, Vector3};
use touchplan_kinematics::LinkRef;

use crate::config::ControllerKind;
use crate::feedback::Phase;
use crate::types::{JointVector, MAX_CONTACTS};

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
    /// is in [`Resolved::sigma_min`](crate::rmrc::Resolved::sigma_min)).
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
