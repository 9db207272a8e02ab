//! Names of the flags and enumeration codes of the contract: what the JSON form writes instead
//! of bare integers (`"flags": ["powered", "enabled"]`, `"state": "running"`), what the topic
//! command line reads, and what `ipc/LAYOUT.md` and the Python module list.
//!
//! Each table pairs a code (a flag's bit value, or an enumeration's code) with a snake-case
//! name. A test checks the tables against the constants and enumerations they name.

use crate::types::*;

/// The names of one set of flags or codes.
#[derive(Debug, PartialEq, Eq)]
pub struct Names {
    /// The table's name (`JointStateFlags`, `StageState`, ...); the Python module's class.
    pub name: &'static str,
    /// What the codes are.
    pub doc: &'static str,
    /// `(code, name)` pairs; flags: one bit each.
    pub entries: &'static [(i64, &'static str)],
}

impl Names {
    /// The name of `code`.
    pub fn name_of(&self, code: i64) -> Option<&'static str> {
        self.entries.iter().find(|e| e.0 == code).map(|e| e.1)
    }

    /// The code of `name`.
    pub fn code_of(&self, name: &str) -> Option<i64> {
        self.entries.iter().find(|e| e.1 == name).map(|e| e.0)
    }

    /// Every name, in table order.
    pub fn names(&self) -> impl Iterator<Item = &'static str> + '_ {
        self.entries.iter().map(|e| e.1)
    }
}

/// Every table, in the order `ipc/LAYOUT.md` lists them.
pub const ALL: &[&Names] = &[
    &CAN_FRAME_FLAGS,
    &TACTILE_FLAGS,
    &CONTACT_FLAGS,
    &JOINT_STATE_FLAGS,
    &COMMAND_MODE,
    &PLANNER_FLAGS,
    &CONTROLLER_KIND,
    &GOAL_STATE,
    &GOAL_REFUSAL,
    &STAGE_STATE,
    &RELAY_REASON,
    &CONTROL_OP,
    &CIA402_MODE,
    &PROCESS_DATA_IN_FLAGS,
    &SIM_CONTROL_OP,
];

const fn c(code: u32) -> i64 {
    code as i64
}

/// [`CanFrame::flags`].
pub const CAN_FRAME_FLAGS: Names = Names {
    name: "CanFrameFlags",
    doc: "CanFrame.flags",
    entries: &[
        (CanFrame::EXTENDED as i64, "extended"),
        (CanFrame::RTR as i64, "rtr"),
        (CanFrame::ERROR as i64, "error"),
        (CanFrame::FD as i64, "fd"),
    ],
};

/// [`TactileSample::flags`].
pub const TACTILE_FLAGS: Names = Names {
    name: "TactileSampleFlags",
    doc: "TactileSample.flags",
    entries: &[
        (c(TactileSample::VALID), "valid"),
        (c(TactileSample::SATURATED), "saturated"),
        (c(TactileSample::STALE), "stale"),
        (c(TactileSample::GRAVITY_COMPENSATED), "gravity_compensated"),
        (c(TactileSample::ORIENTATION_STALE), "orientation_stale"),
    ],
};

/// [`Contact::flags`].
pub const CONTACT_FLAGS: Names = Names {
    name: "ContactFlags",
    doc: "Contact.flags",
    entries: &[
        (c(Contact::VALID), "valid"),
        (c(Contact::STALE), "stale"),
        (c(Contact::THRESHOLD_APPLIED), "threshold_applied"),
        (c(Contact::IN_CONTACT), "in_contact"),
        (c(Contact::SATURATED), "saturated"),
    ],
};

/// [`JointState::flags`].
pub const JOINT_STATE_FLAGS: Names = Names {
    name: "JointStateFlags",
    doc: "JointState.flags",
    entries: &[
        (c(JointState::POWERED), "powered"),
        (c(JointState::ENABLED), "enabled"),
        (c(JointState::HOLDING), "holding"),
        (c(JointState::CLAMPED), "clamped"),
        (c(JointState::FAULT), "fault"),
        (c(JointState::INPUTS_STALE), "inputs_stale"),
        (c(JointState::BUS_LOST), "bus_lost"),
        (c(JointState::ENABLE_INHIBITED), "enable_inhibited"),
        (c(JointState::LOCKSTEP_LATE), "lockstep_late"),
    ],
};

/// [`JointCommand::mode`].
pub const COMMAND_MODE: Names = Names {
    name: "JointCommandMode",
    doc: "JointCommand.mode: cyclic synchronous velocity or position",
    entries: &[
        (c(JointCommand::VELOCITY), "velocity"),
        (c(JointCommand::POSITION), "position"),
    ],
};

/// [`PlannerStatus::flags`].
pub const PLANNER_FLAGS: Names = Names {
    name: "PlannerStatusFlags",
    doc: "PlannerStatus.flags",
    entries: &[
        (c(PlannerStatus::CONTACT_STALE), "contact_stale"),
        (c(PlannerStatus::LIMITER_ACTIVE), "limiter_active"),
        (c(PlannerStatus::TASK_RELAXED), "task_relaxed"),
        (c(PlannerStatus::TRAJECTORY_DONE), "trajectory_done"),
        (c(PlannerStatus::GOAL_RESUMED), "goal_resumed"),
    ],
};

/// [`PlannerStatus::controller`]: the planner's `ControllerKind` in declaration order (the
/// names of its configuration file).
pub const CONTROLLER_KIND: Names = Names {
    name: "ControllerKind",
    doc: "PlannerStatus.controller: the planner's active controller",
    entries: &[
        (0, "baseline"),
        (1, "gradient"),
        (2, "nullspace"),
        (3, "taskspace"),
        (4, "jointspace"),
        (5, "combined"),
    ],
};

/// [`GoalState`] codes.
pub const GOAL_STATE: Names = Names {
    name: "GoalState",
    doc: "where a goal stands (PlannerStatus.goal_state, ActiveGoal.state)",
    entries: &[
        (GoalState::None as i64, "none"),
        (GoalState::Active as i64, "active"),
        (GoalState::Done as i64, "done"),
    ],
};

/// [`GoalRefusal`] codes.
pub const GOAL_REFUSAL: Names = Names {
    name: "GoalRefusal",
    doc: "why a goal was refused (PlannerStatus.refusal)",
    entries: &[
        (GoalRefusal::None as i64, "none"),
        (GoalRefusal::Count as i64, "count"),
        (GoalRefusal::NotFinite as i64, "not_finite"),
        (GoalRefusal::OutOfReach as i64, "out_of_reach"),
        (GoalRefusal::OutsideWorkspace as i64, "outside_workspace"),
        (GoalRefusal::InCollision as i64, "in_collision"),
        (GoalRefusal::Speed as i64, "speed"),
        (GoalRefusal::Duration as i64, "duration"),
        (GoalRefusal::TooFast as i64, "too_fast"),
        (GoalRefusal::Path as i64, "path"),
    ],
};

/// [`crate::StageState`] codes.
pub const STAGE_STATE: Names = Names {
    name: "StageState",
    doc: "a stage's state (Heartbeat.state, StageStatus.state, ControlResponse.state)",
    entries: &[
        (crate::StageState::Starting as i64, "starting"),
        (crate::StageState::Ready as i64, "ready"),
        (crate::StageState::Running as i64, "running"),
        (crate::StageState::Degraded as i64, "degraded"),
        (crate::StageState::Fault as i64, "fault"),
        (crate::StageState::Stopping as i64, "stopping"),
    ],
};

/// [`RelayState::reason`].
pub const RELAY_REASON: Names = Names {
    name: "RelayReason",
    doc: "RelayState.reason: why the relay is off (none while energized)",
    entries: &[
        (0, "none"),
        (c(RelayState::CUT_INITIAL), "cut_initial"),
        (c(RelayState::CUT_COMMANDED), "cut_commanded"),
        (c(RelayState::CUT_TIMEOUT), "cut_timeout"),
    ],
};

/// [`ControlRequest::op`].
pub const CONTROL_OP: Names = Names {
    name: "ControlOp",
    doc: "ControlRequest.op",
    entries: &[
        (c(ControlRequest::STATUS), "status"),
        (c(ControlRequest::STOP), "stop"),
        (c(ControlRequest::RESTART), "restart"),
    ],
};

/// CiA 402 modes of operation (0x6060 / 0x6061) as the drives use them.
pub const CIA402_MODE: Names = Names {
    name: "Cia402Mode",
    doc: "CiA 402 modes of operation (DriveOutputs.mode, DriveInputs.mode_display)",
    entries: &[
        (0, "none"),
        (1, "profile_position"),
        (3, "profile_velocity"),
        (4, "profile_torque"),
        (6, "homing"),
        (8, "csp"),
        (9, "csv"),
        (10, "cst"),
    ],
};

/// [`ProcessDataIn::flags`].
pub const PROCESS_DATA_IN_FLAGS: Names = Names {
    name: "ProcessDataInFlags",
    doc: "ProcessDataIn.flags",
    entries: &[(ProcessDataIn::POWERED as i64, "powered")],
};

/// [`SimControl::op`].
pub const SIM_CONTROL_OP: Names = Names {
    name: "SimControlOp",
    doc: "SimControl.op: loads and fault injection",
    entries: &[
        (c(SimControl::COVER_FORCE), "cover_force"),
        (c(SimControl::CLEAR_COVER_FORCE), "clear_cover_force"),
        (c(SimControl::CAN_DROP), "can_drop"),
        (c(SimControl::CAN_CORRUPT), "can_corrupt"),
        (c(SimControl::CAN_STALL), "can_stall"),
        (c(SimControl::DRIVE_FAULT), "drive_fault"),
        (c(SimControl::CLEAR_FAULTS), "clear_faults"),
        (c(SimControl::OBSTACLE), "obstacle"),
        (c(SimControl::EXCHANGE_STALL), "exchange_stall"),
        (c(SimControl::ENCODER_OFFSET), "encoder_offset"),
    ],
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_codes_are_unique_and_snake_case() {
        let mut tables = std::collections::HashSet::new();
        for t in ALL {
            assert!(tables.insert(t.name), "table {} twice", t.name);
            let mut names = std::collections::HashSet::new();
            let mut codes = std::collections::HashSet::new();
            for &(code, name) in t.entries {
                assert!(names.insert(name), "{}: {name} twice", t.name);
                assert!(codes.insert(code), "{}: code {code} twice", t.name);
                assert!(
                    !name.is_empty()
                        && name
                            .chars()
                            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_'),
                    "{}: {name:?}",
                    t.name
                );
            }
        }
    }

    #[test]
    fn flag_tables_hold_single_bits() {
        for t in ALL.iter().filter(|t| t.name.ends_with("Flags")) {
            for &(code, name) in t.entries {
                assert_eq!(code.count_ones(), 1, "{}: {name}", t.name);
            }
        }
    }

    #[test]
    fn the_tables_agree_with_the_enumerations() {
        for r in GoalRefusal::ALL {
            assert_eq!(GOAL_REFUSAL.name_of(r as i64), Some(r.as_str()));
        }
        assert_eq!(GOAL_REFUSAL.entries.len(), GoalRefusal::ALL.len());
        for (code, name) in GOAL_STATE.entries {
            let s = GoalState::from_code(*code as u32).expect("goal state");
            assert_eq!(s.as_str(), *name);
        }
        for (code, name) in STAGE_STATE.entries {
            let s = crate::StageState::from_code(*code as u32).expect("stage state");
            assert_eq!(s.as_str(), *name);
        }
        assert!(crate::StageState::from_code(STAGE_STATE.entries.len() as u32).is_none());
        assert!(GoalState::from_code(GOAL_STATE.entries.len() as u32).is_none());
        assert_eq!(SIM_CONTROL_OP.code_of("exchange_stall"), Some(9));
        assert_eq!(SIM_CONTROL_OP.name_of(1), Some("cover_force"));
    }
}
