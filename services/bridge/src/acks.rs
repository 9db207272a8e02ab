//! [`AckTracker`]: the planner's answers to the goals the bridge relayed, turned into
//! acknowledgements for the network.
//!
//! The planner validates every goal on `planner/goal` against the robot and answers in
//! `planner/status`: `goal_id` with state active (accepted) then done, or `refused_goal_id` with
//! a `refusal` code (and `refused_goals` counting up). For each relayed goal the tracker watches
//! the statuses produced after it was sent and emits, in order: `accepted` then `done` (or
//! `preempted` when another goal takes over first), or `refused` with the reason; `timeout` when
//! the planner says nothing within the configured time (no planner running).

use touchplan_ipc::{GoalRefusal, GoalState, PlannerStatus};

/// Where an acknowledged goal came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// `TaskGoal` JSON on the plain key.
    Json,
    /// A ROS 2 `geometry_msgs/msg/PointStamped`.
    Ros2,
}

impl Source {
    /// Lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Json => "json",
            Self::Ros2 => "ros2",
        }
    }
}

/// What an acknowledgement says.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum AckStatus {
    /// The bridge refused the write (not writable, malformed, busy): never reached the planner.
    Rejected(String),
    /// Relayed to the planner; its answer follows.
    Relayed,
    /// The planner follows it.
    Accepted,
    /// The planner refused it.
    Refused(GoalRefusal),
    /// Its last way-point is reached.
    Done,
    /// Another goal (or none) took over before it was done.
    Preempted,
    /// The planner said nothing about it in time.
    Timeout,
}

/// One acknowledgement.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ack {
    /// The goal's id (0 where a rejected write had none).
    pub goal_id: u64,
    /// Where the goal came from.
    pub source: Source,
    /// What happened.
    pub status: AckStatus,
}

impl Ack {
    /// The acknowledgement as one JSON object.
    pub fn to_json(&self, t_ns: u64) -> String {
        let mut v = serde_json::json!({
            "goal_id": self.goal_id,
            "source": self.source.as_str(),
            "t_ns": t_ns,
        });
        let (status, extra) = match &self.status {
            AckStatus::Rejected(why) => ("rejected", Some(("reason", why.clone()))),
            AckStatus::Relayed => ("relayed", None),
            AckStatus::Accepted => ("accepted", None),
            AckStatus::Refused(r) => ("refused", Some(("refusal", r.as_str().to_string()))),
            AckStatus::Done => ("done", None),
            AckStatus::Preempted => ("preempted", None),
            AckStatus::Timeout => ("timeout", None),
        };
        v["status"] = status.into();
        if let Some((k, s)) = extra {
            v[k] = s.into();
        }
        v.to_string()
    }
}

#[derive(Debug, Clone, Copy)]
struct Pending {
    goal_id: u64,
    source: Source,
    sent_ns: u64,
    deadline_ns: u64,
    refused_base: u64,
    accepted: bool,
}

/// At most this many goals are followed at once (the oldest is forgotten past it).
pub const MAX_PENDING: usize = 16;

/// Follows relayed goals through the planner's statuses.
#[derive(Debug)]
pub struct AckTracker {
    pending: Vec<Pending>,
    timeout_ns: u64,
    refused_seen: u64,
}

impl AckTracker {
    /// A tracker whose goals time out after `timeout_ns` without an answer.
    pub fn new(timeout_ns: u64) -> Self {
        Self {
            pending: Vec::with_capacity(MAX_PENDING),
            timeout_ns,
            refused_seen: 0,
        }
    }

    /// Goals followed right now.
    pub fn len(&self) -> usize {
        self.pending.len()
    }

    /// Whether no goal is followed.
    pub fn is_empty(&self) -> bool {
        self.pending.is_empty()
    }

    /// A goal was published at `sent_ns` (its header's `t_produced_ns`).
    pub fn relayed(&mut self, goal_id: u64, source: Source, sent_ns: u64) {
        self.pending.retain(|p| p.goal_id != goal_id);
        if self.pending.len() == MAX_PENDING {
            self.pending.remove(0);
        }
        self.pending.push(Pending {
            goal_id,
            source,
            sent_ns,
            deadline_ns: sent_ns.saturating_add(self.timeout_ns),
            refused_base: self.refused_seen,
            accepted: false,
        });
    }

    /// A planner status: emits what it answers.
    pub fn status(&mut self, s: &PlannerStatus, mut emit: impl FnMut(Ack)) {
        let t = s.header.t_produced_ns;
        let state = GoalState::from_code(s.goal_state);
        self.pending.retain_mut(|p| {
            if t <= p.sent_ns {
                return true;
            }
            let ack = |status| Ack {
                goal_id: p.goal_id,
                source: p.source,
                status,
            };
            if !p.accepted {
                if s.refused_goal_id == p.goal_id && s.refused_goals > p.refused_base {
                    let why = GoalRefusal::from_code(s.refusal).unwrap_or(GoalRefusal::None);
                    emit(ack(AckStatus::Refused(why)));
                    return false;
                }
                if s.goal_id == p.goal_id
                    && matches!(state, Some(GoalState::Active | GoalState::Done))
                {
                    p.accepted = true;
                    emit(ack(AckStatus::Accepted));
                } else {
                    return true;
                }
            }
            if s.goal_id != p.goal_id || state == Some(GoalState::None) {
                emit(ack(AckStatus::Preempted));
                return false;
            }
            if state == Some(GoalState::Done) {
                emit(ack(AckStatus::Done));
                return false;
            }
            true
        });
        self.refused_seen = self.refused_seen.max(s.refused_goals);
    }

    /// Time passes: goals the planner did not answer in time.
    pub fn tick(&mut self, now_ns: u64, mut emit: impl FnMut(Ack)) {
        self.pending.retain(|p| {
            if !p.accepted && now_ns > p.deadline_ns {
                emit(Ack {
                    goal_id: p.goal_id,
                    source: p.source,
                    status: AckStatus::Timeout,
                });
                false
            } else {
                true
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(
        t: u64,
        goal: u64,
        state: GoalState,
        refused: (u64, GoalRefusal, u64),
    ) -> PlannerStatus {
        let mut s = PlannerStatus {
            goal_id: goal,
            goal_state: state as u32,
            refused_goal_id: refused.0,
            refusal: refused.1 as u32,
            refused_goals: refused.2,
            ..Default::default()
        };
        s.header.t_produced_ns = t;
        s
    }

    fn run(tr: &mut AckTracker, s: PlannerStatus) -> Vec<AckStatus> {
        let mut out = Vec::new();
        tr.status(&s, |a| out.push(a.status));
        out
    }

    #[test]
    fn accepted_then_done() {
        let mut tr = AckTracker::new(1000);
        let none = (0, GoalRefusal::None, 0);
        assert!(run(&mut tr, status(5, 0, GoalState::None, none)).is_empty());
        tr.relayed(7, Source::Json, 10);
        // A status from before the goal was sent says nothing about it.
        assert!(run(&mut tr, status(9, 7, GoalState::Active, none)).is_empty());
        assert!(run(&mut tr, status(11, 0, GoalState::None, none)).is_empty());
        assert_eq!(
            run(&mut tr, status(12, 7, GoalState::Active, none)),
            [AckStatus::Accepted]
        );
        assert!(run(&mut tr, status(13, 7, GoalState::Active, none)).is_empty());
        assert_eq!(
            run(&mut tr, status(14, 7, GoalState::Done, none)),
            [AckStatus::Done]
        );
        assert!(tr.is_empty());
    }

    #[test]
    fn refused_with_its_reason_and_not_confused_with_an_old_refusal() {
        let mut tr = AckTracker::new(1000);
        // Goal 7 was refused once before the bridge relayed it again.
        run(
            &mut tr,
            status(5, 0, GoalState::None, (7, GoalRefusal::Speed, 1)),
        );
        tr.relayed(7, Source::Ros2, 10);
        assert!(
            run(
                &mut tr,
                status(11, 0, GoalState::None, (7, GoalRefusal::Speed, 1))
            )
            .is_empty()
        );
        let mut acks = Vec::new();
        tr.status(
            &status(12, 0, GoalState::None, (7, GoalRefusal::OutOfReach, 2)),
            |a| acks.push(a),
        );
        assert_eq!(
            acks,
            [Ack {
                goal_id: 7,
                source: Source::Ros2,
                status: AckStatus::Refused(GoalRefusal::OutOfReach)
            }]
        );
        let j = acks[0].to_json(99);
        let v: serde_json::Value = serde_json::from_str(&j).expect("JSON");
        assert_eq!(v["status"], "refused");
        assert_eq!(v["refusal"], "out_of_reach");
        assert_eq!(v["goal_id"], 7);
        assert_eq!(v["source"], "ros2");
    }

    #[test]
    fn preempted_and_timed_out() {
        let none = (0, GoalRefusal::None, 0);
        let mut tr = AckTracker::new(100);
        tr.relayed(1, Source::Json, 10);
        assert_eq!(
            run(&mut tr, status(11, 1, GoalState::Active, none)),
            [AckStatus::Accepted]
        );
        assert_eq!(
            run(&mut tr, status(12, 2, GoalState::Active, none)),
            [AckStatus::Preempted]
        );
        tr.relayed(3, Source::Json, 20);
        let mut out = Vec::new();
        tr.tick(100, |a| out.push(a.status.clone()));
        assert!(out.is_empty());
        tr.tick(121, |a| out.push(a.status.clone()));
        assert_eq!(out, [AckStatus::Timeout]);
        assert!(tr.is_empty());
    }

    #[test]
    fn the_tracker_is_bounded() {
        let mut tr = AckTracker::new(100);
        for id in 0..(MAX_PENDING as u64 + 5) {
            tr.relayed(id, Source::Json, 1);
        }
        assert_eq!(tr.len(), MAX_PENDING);
    }
}
