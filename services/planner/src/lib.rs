//! touchplan-planner: the tactile-feedback motion planner of section IV of Schuetz et al.,
//! as a library that one 1 kHz stage calls once per cycle.
//!
//! Its one job: from the measured joint state and the contact forces, compute the commanded
//! joint velocity of a redundant manipulator that follows a task-space path while it reduces
//! the contact forces, by Resolved Motion Rate Control extended by tactile feedback.
//!
//! | module | paper |
//! |---|---|
//! | [`rmrc`] | eq. (8): weighted damped pseudoinverse `J_w#`, nullspace projector `N_w`, drift compensation |
//! | [`costs`] | eq. (9): joint-limit and collision-avoidance costs and gradients |
//! | [`gradient`] | eqs. (10)-(14): the elastic potential in the nullspace gradient |
//! | [`framework`] | eqs. (15)-(29): inputs in task, joint and nullspace; contact-space projection `k_n`, `k_t`, `k_j` |
//! | [`feedback`] | eqs. (30)-(34): second-order feedback-linearising controller, continuous feedforward, integral transition |
//! | [`extensions`] | IV-E: nullspace velocity limitation, smooth blend weight (the force threshold, eq. (35), is `touchplan_filter::threshold`) |
//! | [`combined`] | IV-D, VI: the combined nullspace + task-space controller, bounded path relaxation |
//! | [`stiffness`] | IV-C: online estimate of the contact stiffness `c` of eq. (28) (recursive least squares) |
//! | [`trajectory`] | straight task-space lines through waypoints, minimum-jerk timing |
//! | [`goal`], [`active_goal`] | the goal policy (reach, workspace, fixed geometry, speeds) and the followed goal, kept across instances |
//! | [`config`] | [`PlannerConfig`] from TOML, section V values as defaults |
//! | [`planner`] | [`Planner`]: the whole cycle, multiple contacts (IV-F), no allocation |
//! | [`stage`] | the stage's cycle ([`touchplan_runtime::cycle::CycleStep`]): joint state + contact force -> command, status, goal changes |
//! | [`ports`] | the stage binary's iceoryx2 wiring of [`stage`] |
//!
//! All joint-space quantities are fixed-capacity ([`MAX_JOINTS`] = 16) with `dof` active
//! entries; inactive entries are exactly zero and never affect a result. The robot model is
//! `touchplan-kinematics`.
//!
//! ```
//! use std::path::Path;
//! use touchplan_kinematics::Chain;
//! use touchplan_planner::{Planner, PlannerConfig};
//!
//! let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
//! let config = PlannerConfig::load(&dir.join("planner/default.toml")).expect("valid config");
//! let chain = Chain::from_urdf_file(&dir.join("robot/crops9.urdf"), "base_link", "tool0").expect("model");
//! let q = chain.mid_configuration();
//! let mut planner = Planner::new(chain, &config).expect("config fits the model");
//! planner.start_from(&q, &Default::default());
//! let mut input = planner.input_template();
//! input.q = q;
//! let out = planner.step(&input);   // per cycle: no allocation
//! assert!(out.status.fault.is_none() && out.q_dot.norm() < 1e-6); // holding still
//! ```
#![forbid(unsafe_code)]

pub mod active_goal;
pub mod combined;
pub mod config;
pub mod costs;
pub mod extensions;
pub mod feedback;
pub mod framework;
pub mod goal;
pub mod gradient;
pub mod planner;
pub mod ports;
pub mod rmrc;
pub mod stage;
pub mod stiffness;
pub mod trajectory;
mod types;

pub use config::{ConfigError, ControllerKind, PlannerConfig};
pub use planner::{
    ContactInput, ContactReport, ContactState, Fault, Planner, PlannerError, PlannerInput,
    PlannerOutput, PlannerStatus,
};
pub use types::{
    JointMatrix, JointVector, MAX_CONTACTS, MAX_JOINTS, PositionJacobian, PseudoInverse,
    active_mask,
};

#[cfg(test)]
mod testutil;
