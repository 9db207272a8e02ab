//! The channels a recording holds: one per publish-subscribe topic of
//! [`touchplan_ipc::topics`] (event services carry no data and are not recorded).
//!
//! In the MCAP file a channel's topic is the service name below the namespace (e.g.
//! `ethercat/joint_state`), its schema is named by the iceoryx2 type name (e.g.
//! `touchplan.JointState.v1`), and its metadata holds the namespace and the full service name.

use touchplan_ipc::{PubSubQos, topics};

/// One recorded topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Channel {
    /// [`topics::JOINT_STATE`].
    JointState,
    /// [`topics::TACTILE`].
    Tactile,
    /// [`topics::CONTACT_FORCE`].
    ContactForce,
    /// [`topics::JOINT_COMMAND`].
    JointCommand,
    /// [`topics::PLANNER_STATUS`].
    PlannerStatus,
    /// [`topics::TASK_GOAL`].
    TaskGoal,
    /// [`topics::HEARTBEAT`].
    Heartbeat,
    /// [`topics::POWER_COMMAND`].
    PowerCommand,
    /// [`topics::RELAY_STATE`].
    RelayState,
    /// [`topics::PROCESS_DATA_OUT`].
    ProcessDataOut,
    /// [`topics::PROCESS_DATA_IN`].
    ProcessDataIn,
    /// [`topics::CAN_BUS`].
    CanBus,
    /// [`topics::SIM_CONTROL`].
    SimControl,
}

impl Channel {
    /// Every channel, in a fixed order (the order of the per-channel summary).
    pub const ALL: [Channel; 13] = [
        Channel::JointState,
        Channel::Tactile,
        Channel::ContactForce,
        Channel::JointCommand,
        Channel::PlannerStatus,
        Channel::TaskGoal,
        Channel::Heartbeat,
        Channel::PowerCommand,
        Channel::RelayState,
        Channel::ProcessDataOut,
        Channel::ProcessDataIn,
        Channel::CanBus,
        Channel::SimControl,
    ];

    /// Position in [`Channel::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Short name (`joint_state`, `tactile`, ...), as used on command lines.
    pub fn key(self) -> &'static str {
        match self {
            Channel::JointState => "joint_state",
            Channel::Tactile => "tactile",
            Channel::ContactForce => "contact_force",
            Channel::JointCommand => "joint_command",
            Channel::PlannerStatus => "planner_status",
            Channel::TaskGoal => "task_goal",
            Channel::Heartbeat => "heartbeat",
            Channel::PowerCommand => "power_command",
            Channel::RelayState => "relay_state",
            Channel::ProcessDataOut => "process_data_out",
            Channel::ProcessDataIn => "process_data_in",
            Channel::CanBus => "can_bus",
            Channel::SimControl => "sim_control",
        }
    }

    /// The channel of a short name.
    pub fn from_key(key: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.key() == key)
    }

    /// The MCAP topic: the service name below the namespace (`ethercat/joint_state`).
    pub fn topic(self) -> &'static str {
        match self {
            Channel::JointState => topics::JOINT_STATE.suffix,
            Channel::Tactile => topics::TACTILE.suffix,
            Channel::ContactForce => topics::CONTACT_FORCE.suffix,
            Channel::JointCommand => topics::JOINT_COMMAND.suffix,
            Channel::PlannerStatus => topics::PLANNER_STATUS.suffix,
            Channel::TaskGoal => topics::TASK_GOAL.suffix,
            Channel::Heartbeat => topics::HEARTBEAT.suffix,
            Channel::PowerCommand => topics::POWER_COMMAND.suffix,
            Channel::RelayState => topics::RELAY_STATE.suffix,
            Channel::ProcessDataOut => topics::PROCESS_DATA_OUT.suffix,
            Channel::ProcessDataIn => topics::PROCESS_DATA_IN.suffix,
            Channel::CanBus => topics::CAN_BUS.suffix,
            Channel::SimControl => topics::SIM_CONTROL.suffix,
        }
    }

    /// The channel of an MCAP topic.
    pub fn from_topic(topic: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.topic() == topic)
    }

    /// The iceoryx2 type name of the payload, also the MCAP schema name.
    pub fn type_name(self) -> &'static str {
        use touchplan_ipc::*;
        match self {
            Channel::JointState => JointState::TYPE_NAME,
            Channel::Tactile => TactileSample::TYPE_NAME,
            Channel::ContactForce => ContactForce::TYPE_NAME,
            Channel::JointCommand => JointCommand::TYPE_NAME,
            Channel::PlannerStatus => PlannerStatus::TYPE_NAME,
            Channel::TaskGoal => TaskGoal::TYPE_NAME,
            Channel::Heartbeat => Heartbeat::TYPE_NAME,
            Channel::PowerCommand => PowerCommand::TYPE_NAME,
            Channel::RelayState => RelayState::TYPE_NAME,
            Channel::ProcessDataOut => ProcessDataOut::TYPE_NAME,
            Channel::ProcessDataIn => ProcessDataIn::TYPE_NAME,
            Channel::CanBus => CanFrame::TYPE_NAME,
            Channel::SimControl => SimControl::TYPE_NAME,
        }
    }

    /// The topic's QoS in the contract.
    pub fn qos(self) -> PubSubQos {
        match self {
            Channel::JointState => topics::JOINT_STATE.qos,
            Channel::Tactile => topics::TACTILE.qos,
            Channel::ContactForce => topics::CONTACT_FORCE.qos,
            Channel::JointCommand => topics::JOINT_COMMAND.qos,
            Channel::PlannerStatus => topics::PLANNER_STATUS.qos,
            Channel::TaskGoal => topics::TASK_GOAL.qos,
            Channel::Heartbeat => topics::HEARTBEAT.qos,
            Channel::PowerCommand => topics::POWER_COMMAND.qos,
            Channel::RelayState => topics::RELAY_STATE.qos,
            Channel::ProcessDataOut => topics::PROCESS_DATA_OUT.qos,
            Channel::ProcessDataIn => topics::PROCESS_DATA_IN.qos,
            Channel::CanBus => topics::CAN_BUS.qos,
            Channel::SimControl => topics::SIM_CONTROL.qos,
        }
    }
}

impl std::fmt::Display for Channel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.key())
    }
}

impl std::str::FromStr for Channel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::from_key(s).ok_or_else(|| {
            let keys: Vec<&str> = Self::ALL.iter().map(|c| c.key()).collect();
            format!("unknown channel {s:?}; known: {}", keys.join(", "))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_topics_and_indices_round_trip() {
        for (i, c) in Channel::ALL.into_iter().enumerate() {
            assert_eq!(c.index(), i);
            assert_eq!(Channel::from_key(c.key()), Some(c));
            assert_eq!(Channel::from_topic(c.topic()), Some(c));
            assert!(c.type_name().starts_with("touchplan."));
        }
        assert!("nope".parse::<Channel>().is_err());
    }
}
