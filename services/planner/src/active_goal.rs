//! The goal the planner follows, its progress and its acknowledgement, and its hand-over to the
//! next planner instance: a goal outlives the instance that follows it.
//!
//! [`GoalFollower::offer`] takes a [`TaskGoal`] through the goal policy ([`crate::goal`]): an
//! accepted goal becomes the trajectory and the active goal; a refused one changes nothing and
//! is remembered with its [`GoalRefusal`] code. Either way the goal counts as handled: its send
//! time (`header.t_produced_ns`, CLOCK_MONOTONIC of the host) is kept, and a goal sent no later
//! than the newest handled one is not taken again (the service's history hands the last goal of
//! every live client to a new instance: without this a restarted planner would start the same
//! goal again from its first way-point).
//!
//! After every step [`GoalFollower::after_step`] counts the way-points reached. Every change
//! (accepted, refused, a way-point reached, done) is an [`ActiveGoal`] sample for
//! `planner/active_goal`; the supervisor keeps the newest for the next instance, which calls
//! [`GoalFollower::resume`] with it before its first step: it continues from the measured pose
//! to the next way-point not yet reached, then through the rest, with the goal's own timing.

use crate::Planner;
use crate::goal::{GoalLimits, GoalTiming, accept};
use crate::trajectory::{Timing, TrajectoryError};
use nalgebra::Vector3;
use touchplan_ipc::{ActiveGoal, GoalRefusal, GoalState, MAX_WAYPOINTS, PlannerStatus, TaskGoal};

/// What [`GoalFollower::offer`] did with a goal.
#[derive(Debug, Clone, PartialEq)]
pub enum Offer {
    /// Sent no later than the newest handled goal: handled before (by this or an earlier
    /// instance), not taken again.
    AlreadyHandled,
    /// Accepted: the trajectory now follows it (its way-point count).
    Accepted(usize),
    /// Refused (the trajectory is unchanged), with the code and the reason's text.
    Refused(GoalRefusal, String),
}

/// The goal the planner follows (see the module documentation).
#[derive(Debug, Clone)]
pub struct GoalFollower {
    limits: GoalLimits,
    max_accel: f64,
    active: ActiveGoal,
    /// Way-points of the goal before the current trajectory's first segment (a resumed goal's).
    offset: u32,
    resumed: bool,
    refused_goal_id: u64,
    refusal: GoalRefusal,
    refused_goals: u64,
    changed: bool,
}

fn trajectory_error(e: TrajectoryError) -> (GoalRefusal, String) {
    (GoalRefusal::Path, e.to_string())
}

impl GoalFollower {
    /// No goal yet; goals are checked against `limits`, timed with `max_accel` (m/s^2).
    pub fn new(limits: GoalLimits, max_accel: f64) -> Self {
        Self {
            limits,
            max_accel,
            active: ActiveGoal::default(),
            offset: 0,
            resumed: false,
            refused_goal_id: 0,
            refusal: GoalRefusal::None,
            refused_goals: 0,
            changed: false,
        }
    }

    /// The limits goals are checked against.
    pub fn limits(&self) -> &GoalLimits {
        &self.limits
    }

    /// The active goal as it would be handed over now.
    pub fn active(&self) -> &ActiveGoal {
        &self.active
    }

    /// Where the goal stands.
    pub fn state(&self) -> GoalState {
        GoalState::from_code(self.active.state).unwrap_or(GoalState::None)
    }

    /// Goals refused so far.
    pub fn refused_goals(&self) -> u64 {
        self.refused_goals
    }

    fn timing<'a>(&self, timing: &'a GoalTiming, from: usize, count: usize) -> Timing<'a> {
        match timing {
            GoalTiming::Durations(d) => Timing::Durations(&d[from..count]),
            GoalTiming::Speed(v) => Timing::Limits {
                max_speed: *v,
                max_accel: self.max_accel,
            },
        }
    }

    /// A goal from `planner/goal` (sent at `g.header.t_produced_ns`).
    pub fn offer(&mut self, g: &TaskGoal, planner: &mut Planner) -> Offer {
        let sent = g.header.t_produced_ns;
        if self.active.handled_t_ns != 0 && sent <= self.active.handled_t_ns {
            return Offer::AlreadyHandled;
        }
        self.active.handled_t_ns = sent;
        self.changed = true;
        let from = planner.desired().position;
        let result = accept(g, from, &self.limits)
            .map_err(|e| (e.refusal(), e.to_string()))
            .and_then(|a| {
                let timing = self.timing(&a.timing, 0, a.count);
                planner
                    .set_path(a.waypoints(), timing)
                    .map(|()| a.count)
                    .map_err(trajectory_error)
            });
        match result {
            Ok(n) => {
                self.active.goal = *g;
                self.active.state = GoalState::Active as u32;
                self.active.reached = 0;
                self.offset = 0;
                self.resumed = false;
                Offer::Accepted(n)
            }
            Err((code, why)) => {
                self.refused_goal_id = g.goal_id;
                self.refusal = code;
                self.refused_goals += 1;
                Offer::Refused(code, why)
            }
        }
    }

    /// Takes over `kept` (the goal an earlier instance followed, from the supervisor) before the
    /// first step, the planner started from the measured pose: continues to the next way-point
    /// not yet reached and through the rest. A goal that was done holds at its end point.
    pub fn resume(&mut self, kept: &ActiveGoal, planner: &mut Planner) -> Result<(), String> {
        self.active.handled_t_ns = self.active.handled_t_ns.max(kept.handled_t_ns);
        let state = GoalState::from_code(kept.state).unwrap_or(GoalState::None);
        if state == GoalState::None {
            return Ok(());
        }
        let g = &kept.goal;
        let n = (g.count as usize).min(MAX_WAYPOINTS);
        let reached = (kept.reached as usize).min(n);
        let here = planner.desired().position;
        let accepted = accept(g, here, &self.limits).map_err(|e| e.to_string())?;
        let rest: &[Vector3<f64>] = if reached >= n || state == GoalState::Done {
            &accepted.waypoints[n - 1..n] // hold at the end point
        } else {
            &accepted.waypoints[reached..n]
        };
        let from = if reached >= n || state == GoalState::Done {
            n - 1
        } else {
            reached
        };
        let mut durations = [0.0; MAX_WAYPOINTS];
        let timing = match &accepted.timing {
            GoalTiming::Durations(d) => {
                // The first segment starts part-way: its duration shrinks with its length, never
                // faster than the chain's tip speed allows.
                durations[..n - from].copy_from_slice(&d[from..n]);
                let start = if from == 0 {
                    here
                } else {
                    accepted.waypoints[from - 1]
                };
                let full = (accepted.waypoints[from] - start).norm();
                let left = (accepted.waypoints[from] - here).norm();
                let scaled = if full > 0.0 {
                    d[from] * (left / full).min(1.0)
                } else {
                    d[from]
                };
                durations[0] = scaled.max(left / self.limits.speed_limit).max(1e-3);
                Timing::Durations(&durations[..n - from])
            }
            GoalTiming::Speed(v) => Timing::Limits {
                max_speed: *v,
                max_accel: self.max_accel,
            },
        };
        planner.set_path(rest, timing).map_err(|e| e.to_string())?;
        self.active.goal = *g;
        self.active.state = state as u32;
        self.active.reached = from.min(n) as u32;
        if state == GoalState::Done {
            self.active.reached = n as u32;
        }
        self.offset = from as u32;
        self.resumed = true;
        self.changed = true;
        Ok(())
    }

    /// After a step: the way-points reached, done at the end.
    pub fn after_step(&mut self, planner: &Planner) {
        if self.state() != GoalState::Active {
            return;
        }
        let traj = planner.trajectory();
        let n = self.active.goal.count.min(MAX_WAYPOINTS as u32);
        let reached = if traj.is_done() {
            n
        } else {
            (self.offset + traj.clock().0 as u32).min(n)
        };
        if reached != self.active.reached {
            self.active.reached = reached;
            self.changed = true;
        }
        if reached == n {
            self.active.state = GoalState::Done as u32;
            self.changed = true;
        }
    }

    /// The active goal if it changed since the last call (to publish on `planner/active_goal`).
    pub fn take_change(&mut self) -> Option<ActiveGoal> {
        std::mem::take(&mut self.changed).then_some(self.active)
    }

    /// The goal's part of the planner status.
    pub fn fill_status(&self, s: &mut PlannerStatus, planner: &Planner) {
        let state = self.state();
        s.goal_state = state as u32;
        s.goal_id = if state == GoalState::None {
            0
        } else {
            self.active.goal.goal_id
        };
        s.goal_reached = self.active.reached;
        let n = self.active.goal.count.min(MAX_WAYPOINTS as u32);
        s.goal_progress = match state {
            GoalState::None => 0.0,
            GoalState::Done => 1.0,
            GoalState::Active if n > 0 => {
                let within = planner.trajectory().segment_fraction();
                ((f64::from(self.active.reached) + within) / f64::from(n)).clamp(0.0, 1.0)
            }
            GoalState::Active => 0.0,
        };
        if self.resumed && state != GoalState::None {
            s.flags |= PlannerStatus::GOAL_RESUMED;
        }
        s.refusal = self.refusal as u32;
        s.refused_goal_id = self.refused_goal_id;
        s.refused_goals = self.refused_goals;
    }
}
