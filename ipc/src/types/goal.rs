//! The planner's status and goals: [`PlannerStatus`], [`GoalState`], [`GoalRefusal`],
//! [`TaskGoal`], [`ActiveGoal`].

use super::*;
use crate::contract::contract;
use iceoryx2::prelude::ZeroCopySend;

contract! {
    /// What the planner did in cycle k, and where its goal stands (the acknowledgement a client
    /// reads: its goal id as `goal_id` = accepted, as `refused_goal_id` = refused with
    /// `refusal`).
    pub struct PlannerStatus as "touchplan.PlannerStatus.v2" {
        /// `cycle` = k.
        pub header: Header,
        /// The active controller (see the planner's `ControllerKind` codes).
        #[json(code = crate::names::CONTROLLER_KIND)]
        pub controller: u32,
        /// [`PlannerStatus::CONTACT_STALE`] and the other flags.
        #[json(flags = crate::names::PLANNER_FLAGS)]
        pub flags: u32,
        /// Number of contacts with a force past the threshold.
        pub active_contacts: u32,
        /// [`GoalState`] code of the active goal.
        #[json(code = crate::names::GOAL_STATE)]
        pub goal_state: u32,
        /// |w_d - w| (m).
        pub task_error: f64,
        /// End-effector position w, world frame (m).
        pub w: [f64; 3],
        /// Desired end-effector position w_d (m).
        pub w_d: [f64; 3],
        /// k_n, eq. (25), per contact.
        pub k_n: [f64; MAX_CONTACTS],
        /// u_n, eq. (31), per contact.
        pub u_n: [f64; MAX_CONTACTS],
        /// |F_p| per contact (N).
        pub force: [f64; MAX_CONTACTS],
        /// Transition time constant T_t, eq. (34), per contact (s); 0 when not in transition.
        pub t_t: [f64; MAX_CONTACTS],
        /// q_dot^T q_dot of the command.
        pub q_dot_sq: f64,
        /// Compute time of the step (ns).
        pub compute_ns: u64,
        /// The active goal's id (`TaskGoal::goal_id`; 0 with [`GoalState::None`]).
        pub goal_id: u64,
        /// Way-points of the active goal reached so far.
        pub goal_reached: u32,
        /// [`GoalRefusal`] code of the last refused goal (0: none refused yet).
        #[json(code = crate::names::GOAL_REFUSAL)]
        pub refusal: u32,
        /// Fraction of the active goal's path length done (0..=1).
        pub goal_progress: f64,
        /// The id of the last refused goal.
        pub refused_goal_id: u64,
        /// Goals refused since the planner started.
        pub refused_goals: u64,
        /// The contact stiffness estimated online along the force direction, per contact (N/m);
        /// meaningful where the contact's bit in `stiffness_valid` is set.
        pub stiffness: [f64; MAX_CONTACTS],
        /// Bit i: `stiffness[i]` is valid (enough excitation).
        pub stiffness_valid: u32,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u32,
        /// The cycle of the contact force this step used (0: none).
        pub contact_cycle: u64,
        /// Age of the newest tactile data behind that contact force at this cycle's start (ns):
        /// `t_cycle_ns` minus the newest `Contact::source_t_ns` (0: no contact data).
        pub contact_age_ns: u64,
    }
}

impl PlannerStatus {
    /// Contact data missing or stale: following the trajectory without tactile feedback.
    pub const CONTACT_STALE: u32 = 1;
    /// The nullspace velocity limiter scaled u_n,q this cycle.
    pub const LIMITER_ACTIVE: u32 = 2;
    /// The task-space path is being relaxed (combined controller).
    pub const TASK_RELAXED: u32 = 4;
    /// The trajectory has reached its last way-point.
    pub const TRAJECTORY_DONE: u32 = 8;
    /// The active goal was taken over from an earlier planner instance (resumed from the
    /// measured pose at its progress).
    pub const GOAL_RESUMED: u32 = 16;
}

/// Where a goal stands ([`PlannerStatus::goal_state`], [`ActiveGoal::state`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum GoalState {
    /// No goal: the planner follows its configured trajectory (or holds).
    None = 0,
    /// Following the goal.
    Active = 1,
    /// The goal's last way-point is reached; the planner holds there.
    Done = 2,
}

impl GoalState {
    /// From its code.
    pub fn from_code(code: u32) -> Option<Self> {
        Some(match code {
            0 => Self::None,
            1 => Self::Active,
            2 => Self::Done,
            _ => return None,
        })
    }

    /// Lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Active => "active",
            Self::Done => "done",
        }
    }
}

/// Why a goal was refused ([`PlannerStatus::refusal`]). A refused goal changes nothing: the
/// running trajectory stays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum GoalRefusal {
    /// Not refused.
    None = 0,
    /// No way-points, or more than [`MAX_WAYPOINTS`].
    Count = 1,
    /// A way-point is not finite.
    NotFinite = 2,
    /// A way-point lies beyond the chain's reach.
    OutOfReach = 3,
    /// A way-point lies outside the configured workspace box.
    OutsideWorkspace = 4,
    /// A way-point, or the path between two, lies inside the robot's fixed collision geometry.
    InCollision = 5,
    /// `max_speed` is negative, not finite or above what the chain can do.
    Speed = 6,
    /// A duration is negative or not finite.
    Duration = 7,
    /// A segment's duration makes it faster than the chain can move.
    TooFast = 8,
    /// The trajectory could not be built (degenerate path).
    Path = 9,
}

impl GoalRefusal {
    /// Every refusal, in code order.
    pub const ALL: [Self; 10] = [
        Self::None,
        Self::Count,
        Self::NotFinite,
        Self::OutOfReach,
        Self::OutsideWorkspace,
        Self::InCollision,
        Self::Speed,
        Self::Duration,
        Self::TooFast,
        Self::Path,
    ];

    /// From its code.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.get(code as usize).copied()
    }

    /// Snake-case name (for logs, JSON and the command line).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Count => "count",
            Self::NotFinite => "not_finite",
            Self::OutOfReach => "out_of_reach",
            Self::OutsideWorkspace => "outside_workspace",
            Self::InCollision => "in_collision",
            Self::Speed => "speed",
            Self::Duration => "duration",
            Self::TooFast => "too_fast",
            Self::Path => "path",
        }
    }
}

contract! {
    /// A task-space goal: replaces the planner's trajectory at run time.
    pub struct TaskGoal as "touchplan.TaskGoal.v1" {
        /// Who sent it; `cycle` is unused (0).
        pub header: Header,
        /// Caller-chosen id, echoed in [`PlannerStatus`] (`goal_id` once accepted,
        /// `refused_goal_id` when refused).
        pub goal_id: u64,
        /// Number of way-points.
        pub count: u32,
        /// Reserved, zero.
        pub flags: u32,
        /// Maximum end-effector speed along the path (m/s); 0 = planner default.
        pub max_speed: f64,
        /// Way-points of the end effector, world frame (m).
        #[json(count = count)]
        pub waypoints: [[f64; 3]; MAX_WAYPOINTS],
        /// Duration of each segment (s); 0 = from `max_speed`.
        #[json(count = count)]
        pub durations: [f64; MAX_WAYPOINTS],
    }
}

contract! {
    /// The goal the planner follows and how far it got. The planner publishes it on
    /// `planner/active_goal` whenever it changes (a goal accepted or refused, a way-point reached,
    /// the goal done); the supervisor keeps the newest one of the current planner instance and
    /// hands it on `supervisor/active_goal` to the next instance, which continues the same
    /// trajectory from the measured pose: a goal outlives the planner instance that follows it.
    pub struct ActiveGoal as "touchplan.ActiveGoal.v1" {
        /// Sample header (`cycle`: the planner cycle of the change).
        pub header: Header,
        /// [`GoalState`] code.
        #[json(code = crate::names::GOAL_STATE)]
        pub state: u32,
        /// Way-points of `goal` reached so far (the next one is `goal.waypoints[reached]`).
        pub reached: u32,
        /// `header.t_produced_ns` of the newest goal handled (accepted or refused): a goal sent
        /// no later than this has been handled, and a new instance does not take it again.
        pub handled_t_ns: u64,
        /// The goal as accepted (all zero with [`GoalState::None`]).
        pub goal: TaskGoal,
    }
}
