//! The controller's tables: which planner runs, `[rmrc]`, `[contact]`, `[transition]`,
//! `[limiter]`, `[combined]`, `[stiffness]`.

use std::collections::BTreeMap;

use serde::Deserialize;

use crate::feedback::SecondOrder;
use crate::rmrc::Damping;

/// Which planner runs (section V compares the first three).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    /// Eq. (8) only: RMRC with the secondary costs, no tactile feedback.
    Baseline,
    /// Eq. (14): the elastic potential added to the nullspace gradient.
    Gradient,
    /// Eq. (31) with the extensions of IV-E: feedback in the nullspace.
    #[default]
    Nullspace,
    /// The same law with `k_t`: feedback through the task-space input (leaves the path).
    Taskspace,
    /// The same law with `k_j`: feedback through the joint-space input (leaves the path).
    Jointspace,
    /// The nullspace law plus a bounded task-space relaxation where the nullspace runs out.
    Combined,
}

impl ControllerKind {
    /// Lower-case name as in the config file.
    pub fn name(self) -> &'static str {
        match self {
            Self::Baseline => "baseline",
            Self::Gradient => "gradient",
            Self::Nullspace => "nullspace",
            Self::Taskspace => "taskspace",
            Self::Jointspace => "jointspace",
            Self::Combined => "combined",
        }
    }
}

/// `[rmrc]`: eq. (8).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RmrcConfig {
    /// Drift-compensation gain `beta`, 1/s.
    pub beta: f64,
    /// Gradient gain `alpha` of the nullspace term.
    pub alpha: f64,
    /// Diagonal of `W` by joint name; joints not named get 1.
    pub weights: BTreeMap<String, f64>,
    /// Damping switched in below this smallest singular value of `J W^-1/2` (m).
    pub damping_threshold: f64,
    /// Damping `lambda_max` at the singularity (m).
    pub damping_max: f64,
}

impl Default for RmrcConfig {
    fn default() -> Self {
        Self {
            beta: 10.0,
            alpha: 0.05,
            weights: BTreeMap::new(),
            damping_threshold: Damping::default().threshold,
            damping_max: Damping::default().lambda_max,
        }
    }
}

/// Feedforward variant in the config file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeedforwardMode {
    /// No feedforward.
    Off,
    /// Only while in contact (plain eq. (31)).
    ContactOnly,
    /// Continuous feedforward compensation (IV-E.1).
    Continuous,
}

/// `[contact]`: eqs. (28)-(31) and the gradient weight of (10).
///
/// The force threshold `F_th` of eq. (35) is not here: the filter stage applies eq. (35)
/// (`touchplan_filter::threshold`, key `[filter] threshold_n`) and the planner uses the `F_p`
/// it publishes. The old key `contact.force_threshold` is refused with an error saying so
/// ([`REMOVED_KEYS`]).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactConfig {
    /// Design stiffness `c`, N/m.
    pub stiffness: f64,
    /// Time constant `T`, s.
    pub time_constant: f64,
    /// Damping factor `d`.
    pub damping: f64,
    /// Weight `eps_e` of the elastic potential, eq. (10).
    pub epsilon_e: f64,
    /// Guard of `1/k` for `k -> 0`: `k / (k^2 + k_min^2)`, m^2.
    pub k_min: f64,
    /// Feedforward variant.
    pub feedforward: FeedforwardMode,
    /// The planner steps on the joint state of cycle k with the newest contact force the filter
    /// has published (computed in parallel, off the critical path: usually that of cycle k-1);
    /// one older than this many cycles is stale (the filter is late or gone).
    pub max_force_lag_cycles: u64,
}

impl Default for ContactConfig {
    fn default() -> Self {
        let s = SecondOrder::default();
        Self {
            stiffness: s.c,
            time_constant: s.t,
            damping: s.d,
            epsilon_e: 1.0,
            k_min: 1e-3,
            feedforward: FeedforwardMode::Continuous,
            max_force_lag_cycles: 3,
        }
    }
}

/// Transition mode in the config file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TransitionMode {
    /// Keep the integrator after the contact (no transition handling).
    Hold,
    /// Fixed `T_t`.
    Fixed,
    /// `T_t` from the contact-point velocity, eq. (34).
    Distance,
}

/// `[transition]`: integral transition, eqs. (32)-(34).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TransitionConfig {
    /// Mode.
    pub mode: TransitionMode,
    /// `d_t`, m (distance mode).
    pub d_t: f64,
    /// `T_t,max`, s (distance mode).
    pub t_t_max: f64,
    /// Lower bound of `T_t`, s (distance mode).
    pub t_t_min: f64,
    /// `T_t`, s (fixed mode).
    pub t_t_fixed: f64,
}

impl Default for TransitionConfig {
    fn default() -> Self {
        Self {
            mode: TransitionMode::Distance,
            d_t: 0.05,
            t_t_max: 1.0,
            t_t_min: 0.01,
            t_t_fixed: 0.5,
        }
    }
}

/// `[limiter]`: nullspace velocity limitation (IV-E.3).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimiterConfig {
    /// On or off.
    pub enabled: bool,
    /// Limit for prismatic joints, m/s.
    pub prismatic: f64,
    /// Limit for revolute joints, rad/s.
    pub revolute: f64,
}

impl Default for LimiterConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            prismatic: 2.0,
            revolute: 2.0,
        }
    }
}

/// `[combined]`: the nullspace controller plus a bounded task-space relaxation where the
/// nullspace runs out ([`crate::combined`]).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CombinedConfig {
    /// `F_lim`: the force (after the threshold (35)) the task space holds the contact at or
    /// below, N.
    pub force_limit: f64,
    /// `T_r`: time constant of the excess force's decay, s.
    pub time_constant: f64,
    /// `F_on`: the task-space input ramps in from `F_p = 0` to this force, N.
    pub onset_force: f64,
    /// `d_max`: the largest deviation of the end effector from its path, m.
    pub max_deviation: f64,
}

impl Default for CombinedConfig {
    fn default() -> Self {
        let r = crate::combined::Relaxation::default();
        Self {
            force_limit: r.force_limit,
            time_constant: r.time_constant,
            onset_force: r.onset,
            max_deviation: r.max_deviation,
        }
    }
}

impl CombinedConfig {
    /// The relaxation parameters.
    pub fn relaxation(&self) -> crate::combined::Relaxation {
        crate::combined::Relaxation {
            force_limit: self.force_limit,
            time_constant: self.time_constant,
            onset: self.onset_force,
            max_deviation: self.max_deviation,
        }
    }
}

/// `[stiffness]`: online estimation of the contact stiffness `c` ([`crate::stiffness`]).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StiffnessConfig {
    /// Forgetting factor per cycle (memory about `1 ms / (1 - forgetting)`).
    pub forgetting: f64,
    /// Smallest `|F_p|` that goes into the estimate, N.
    pub min_force: f64,
    /// Smallest weighted standard deviation of the contact displacement for a valid estimate, m.
    pub min_excitation: f64,
    /// Largest estimated standard deviation of `c`, relative, for a valid estimate.
    pub max_relative_std: f64,
    /// Smallest number of samples of a contact for a valid estimate.
    pub min_samples: u32,
    /// Plausible range of `c`, N/m.
    pub c_min: f64,
    /// Plausible range of `c`, N/m.
    pub c_max: f64,
    /// A contact after a gap longer than this starts a new estimate, s.
    pub reset_gap_s: f64,
    /// Samples with the contact point slower than this along the force do not go in, m/s.
    pub min_speed: f64,
    /// The first samples of a contact, this long, do not go in (the low-pass settles), s.
    pub settle_s: f64,
    /// Use a valid estimate as `c` in the controllers' gains (eq. (31)) instead of
    /// `contact.stiffness`.
    pub use_for_gains: bool,
    /// The filter stage's low-pass, applied to the contact point's position so that it lags
    /// like the force (config/filter/default.toml): kind.
    pub filter: touchplan_filter::FilterKind,
    /// Its order.
    pub filter_order: usize,
    /// Its cutoff, Hz (sampled at 1 kHz).
    pub filter_cutoff_hz: f64,
}

impl Default for StiffnessConfig {
    fn default() -> Self {
        let s = crate::stiffness::StiffnessSettings::default();
        let f = touchplan_filter::FilterSpec::paper();
        Self {
            forgetting: s.forgetting,
            min_force: s.min_force,
            min_excitation: s.min_excitation,
            max_relative_std: s.max_relative_std,
            min_samples: s.min_samples,
            c_min: s.c_min,
            c_max: s.c_max,
            reset_gap_s: s.reset_gap_s,
            min_speed: s.min_speed,
            settle_s: s.settle_s,
            use_for_gains: false,
            filter: f.kind,
            filter_order: f.order,
            filter_cutoff_hz: f.cutoff_hz,
        }
    }
}

impl StiffnessConfig {
    /// The estimator's settings.
    pub fn settings(&self) -> crate::stiffness::StiffnessSettings {
        crate::stiffness::StiffnessSettings {
            forgetting: self.forgetting,
            min_force: self.min_force,
            min_excitation: self.min_excitation,
            max_relative_std: self.max_relative_std,
            min_samples: self.min_samples,
            c_min: self.c_min,
            c_max: self.c_max,
            reset_gap_s: self.reset_gap_s,
            min_speed: self.min_speed,
            settle_s: self.settle_s,
        }
    }

    /// The position filter's specification (at the planner's 1 kHz).
    pub fn filter_spec(&self) -> touchplan_filter::FilterSpec {
        touchplan_filter::FilterSpec::new(
            self.filter,
            self.filter_order,
            self.filter_cutoff_hz,
            1000.0,
        )
    }
}
