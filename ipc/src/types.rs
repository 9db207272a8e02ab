//! Every sample type that crosses a process boundary.
//!
//! All types are `#[repr(C)]`, fixed size, without implicit padding, and carry an explicit
//! versioned iceoryx2 type name `touchplan.<Name>.v<N>`. Change a layout: bump its version (the
//! test `layout_is_documented` fails otherwise) and regenerate `ipc/LAYOUT.md`.
//!
//! Conventions: SI units (m, rad, N, N m, s), times in nanoseconds of `CLOCK_MONOTONIC`,
//! vectors as `[f64; 3]` (x, y, z) in the frame each field names, booleans as bit flags.

use crate::contract::contract;
use iceoryx2::prelude::ZeroCopySend;

/// Capacity of every joint array. Any serial chain up to this many actuated joints fits.
pub const MAX_JOINTS: usize = 16;
/// Capacity of the contact array of [`ContactForce`] (one contact module per link).
pub const MAX_CONTACTS: usize = 4;
/// Capacity of the way-point list of [`TaskGoal`].
pub const MAX_WAYPOINTS: usize = 16;
/// Length of a stage name in a [`Heartbeat`] (UTF-8, zero padded).
pub const STAGE_NAME_LEN: usize = 32;
/// Length of the text fields of the control service (bytes).
pub const CONTROL_TEXT_LEN: usize = 96;
/// Stages a supervisor's status table holds.
pub const MAX_STAGES: usize = 16;
/// Data capacity of a [`CanFrame`] (CAN FD).
pub const CAN_MAX_DATA: usize = 64;
/// Keys a [`BridgeStatus`] reports one by one.
pub const MAX_BRIDGE_KEYS: usize = 8;

contract! {
    /// Carried first by every sample: enough for latency tools to need nothing else.
    pub struct Header as "touchplan.Header.v1" {
        /// Per-publisher sequence number, +1 per sample, from 0.
        pub seq: u64,
        /// The 1 kHz cycle this sample belongs to (the ethercat stage's tick count); 0 where a
        /// sample is not tied to a cycle.
        pub cycle: u64,
        /// CLOCK_MONOTONIC at the start of that cycle (ns).
        pub t_cycle_ns: u64,
        /// CLOCK_MONOTONIC when the sample was produced, just before sending (ns).
        pub t_produced_ns: u64,
    }
}

contract! {
    /// One CAN or CAN FD frame, as on the sim CAN bus and in recordings.
    pub struct CanFrame as "touchplan.CanFrame.v1" {
        /// `t_produced_ns` is the reception (or, from the sim, transmission) time.
        pub header: Header,
        /// Identifier (11 or 29 bit, see `flags`).
        pub id: u32,
        /// [`CanFrame::EXTENDED`], [`CanFrame::RTR`], [`CanFrame::ERROR`], [`CanFrame::FD`].
        #[json(flags = crate::names::CAN_FRAME_FLAGS)]
        pub flags: u8,
        /// Number of valid bytes in `data` (0..=8, or up to 64 with `FD`).
        pub len: u8,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: [u8; 2],
        /// Payload; bytes past `len` are zero.
        #[json(count = len)]
        pub data: [u8; CAN_MAX_DATA],
    }
}

impl CanFrame {
    /// 29-bit identifier.
    pub const EXTENDED: u8 = 1;
    /// Remote transmission request.
    pub const RTR: u8 = 2;
    /// Error frame.
    pub const ERROR: u8 = 4;
    /// CAN FD frame.
    pub const FD: u8 = 8;

    /// The valid bytes of the payload (`len` clamped to the capacity).
    pub fn payload(&self) -> &[u8] {
        &self.data[..usize::from(self.len).min(CAN_MAX_DATA)]
    }
}

contract! {
    /// The wrench one tactile module measured, eqs. (1)-(5) of the paper, at sensor rate.
    pub struct TactileSample as "touchplan.TactileSample.v1" {
        /// `cycle` is the joint-state cycle whose orientation was used for gravity compensation.
        pub header: Header,
        /// Contact module id (index in the tactile configuration).
        pub module: u32,
        /// [`TactileSample::VALID`] and the other flags.
        #[json(flags = crate::names::TACTILE_FLAGS)]
        pub flags: u32,
        /// The module's rolling counter of this reading.
        pub reading_counter: u32,
        /// Bit i set: sensor i is saturated (at 0 or near its range).
        pub saturated_mask: u32,
        /// Bad frames since start, all kinds.
        pub bad_frames: u64,
        /// The 8 one-axis sensor forces after calibration (N, compression positive).
        pub sensor_forces: [f64; 8],
        /// F_sen, eq. (3), in the module frame (N).
        pub force: [f64; 3],
        /// tau_p, eq. (4), about the module origin, in the module frame (N m).
        pub torque: [f64; 3],
        /// r_hat, eq. (5): the point of the line of action closest to the module origin (m).
        pub line_point: [f64; 3],
        /// The contact point used downstream, in the module frame (m).
        pub contact_point: [f64; 3],
        /// F_sen rotated into the world frame (N).
        pub force_world: [f64; 3],
        /// Orientation of the module frame in the world used for gravity compensation (x, y, z, w).
        pub orientation: [f64; 4],
    }
}

impl TactileSample {
    /// The sample holds a wrench computed from a complete, good reading.
    pub const VALID: u32 = 1;
    /// At least one sensor is saturated: the wrench is a lower bound.
    pub const SATURATED: u32 = 2;
    /// No complete reading within the configured time: the wrench fields are zero.
    pub const STALE: u32 = 4;
    /// Gravity compensation used a fresh link orientation.
    pub const GRAVITY_COMPENSATED: u32 = 8;
    /// The link orientation was not available or old (no joint state).
    pub const ORIENTATION_STALE: u32 = 16;
    /// `contact_point` is the point on the cover of eq. (7), resolved from the wrench; without
    /// the flag it is the module's fixed point (the centre of link 4).
    pub const CONTACT_POINT_VALID: u32 = 32;
}

contract! {
    /// One filtered contact: what the planner's controllers use.
    pub struct Contact as "touchplan.Contact.v1" {
        /// Contact module id (as in [`TactileSample::module`]).
        pub module: u32,
        /// [`Contact::VALID`] and the other flags.
        #[json(flags = crate::names::CONTACT_FLAGS)]
        pub flags: u32,
        /// `header.seq` of the newest tactile sample used.
        pub source_seq: u64,
        /// `header.t_produced_ns` of that tactile sample.
        pub source_t_ns: u64,
        /// Filtered sensor force F_sen (low-pass + direction filter), world frame (N).
        pub force_sen: [f64; 3],
        /// F_p after the force threshold, eq. (35), world frame (N); zero without contact.
        pub force_p: [f64; 3],
        /// The contact point in the module frame (m).
        pub contact_point: [f64; 3],
    }
}

impl Contact {
    /// The contact data is fresh and filtered.
    pub const VALID: u32 = 1;
    /// No fresh tactile data: forces are zero, not an old force.
    pub const STALE: u32 = 2;
    /// `force_p` already has eq. (35) applied.
    pub const THRESHOLD_APPLIED: u32 = 4;
    /// `|force_sen| > F_th`: in contact.
    pub const IN_CONTACT: u32 = 8;
    /// A sensor of the module is saturated.
    pub const SATURATED: u32 = 16;
}

contract! {
    /// The contact forces of cycle k, published by the filter stage.
    pub struct ContactForce as "touchplan.ContactForce.v1" {
        /// `cycle` = k.
        pub header: Header,
        /// Number of valid entries in `contacts`.
        pub count: u32,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u32,
        /// One entry per contact module.
        #[json(count = count)]
        pub contacts: [Contact; MAX_CONTACTS],
    }
}

contract! {
    /// The joint state of cycle k, published by the ethercat stage right after the exchange.
    pub struct JointState as "touchplan.JointState.v1" {
        /// `cycle` = k, `t_cycle_ns` = the tick of cycle k.
        pub header: Header,
        /// Number of joints.
        pub count: u32,
        /// [`JointState::POWERED`] and the other flags.
        #[json(flags = crate::names::JOINT_STATE_FLAGS)]
        pub flags: u32,
        /// Joint positions (m or rad).
        #[json(count = count)]
        pub position: [f64; MAX_JOINTS],
        /// Joint velocities (m/s or rad/s).
        #[json(count = count)]
        pub velocity: [f64; MAX_JOINTS],
        /// CiA 402 statusword of each joint's drive.
        #[json(count = count)]
        pub statusword: [u16; MAX_JOINTS],
        /// Cycle of the command applied in this exchange (0: none).
        pub cmd_cycle: u64,
        /// `t_produced_ns` of that command.
        pub cmd_t_produced_ns: u64,
        /// Deadline misses since start.
        pub deadline_misses: u64,
        /// Misses in a row right now.
        pub consecutive_misses: u32,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u32,
    }
}

impl JointState {
    /// The power relay is energized.
    pub const POWERED: u32 = 1;
    /// All drives are in Operation Enabled.
    pub const ENABLED: u32 = 2;
    /// Commands are missing: the stage is ramping to or holding zero velocity.
    pub const HOLDING: u32 = 4;
    /// A command was clamped to the joint or velocity limits, or a non-finite value dropped.
    pub const CLAMPED: u32 = 8;
    /// A drive reports a fault.
    pub const FAULT: u32 = 16;
    /// The bus exchange of this cycle failed (no answer, bad working counter): the positions and
    /// velocities are the last good inputs.
    pub const INPUTS_STALE: u32 = 1 << 8;
    /// The bus is lost (no good exchange for the EtherCAT stage's `bus_lost_ms`): the drive
    /// states are unknown and `statusword` is 0; the stage reports Fault.
    pub const BUS_LOST: u32 = 1 << 9;
    /// The bus is back after a loss and the drives are held disabled until power is commanded
    /// on again (a `power/command` cut followed by an energize: `touchplan power on`).
    pub const ENABLE_INHIBITED: u32 = 1 << 10;
}

contract! {
    /// The joint command of cycle k, published by the planner; applied at tick k+1.
    pub struct JointCommand as "touchplan.JointCommand.v1" {
        /// `cycle` = k (the joint state it was computed from).
        pub header: Header,
        /// Number of joints.
        pub count: u32,
        /// [`JointCommand::VELOCITY`] or [`JointCommand::POSITION`].
        #[json(code = crate::names::COMMAND_MODE)]
        pub mode: u32,
        /// Joint velocities (m/s or rad/s); used in velocity mode, feed-forward in position mode.
        #[json(count = count)]
        pub velocity: [f64; MAX_JOINTS],
        /// Joint positions (m or rad); used in position mode.
        #[json(count = count)]
        pub position: [f64; MAX_JOINTS],
    }
}

impl JointCommand {
    /// Cyclic synchronous velocity.
    pub const VELOCITY: u32 = 1;
    /// Cyclic synchronous position.
    pub const POSITION: u32 = 2;
}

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

contract! {
    /// One stage instance the supervisor started (inside [`Roster`]).
    pub struct RosterEntry as "touchplan.RosterEntry.v1" {
        /// The stage's name from the launch file, UTF-8, zero padded.
        #[json(text)]
        pub name: [u8; STAGE_NAME_LEN],
        /// Process id of the current instance (0 = none).
        pub pid: u32,
        /// Process id of its warm standby (0 = none).
        pub standby_pid: u32,
    }
}

contract! {
    /// Which process speaks for which stage: published by the supervisor on
    /// `supervisor/roster` whenever an instance starts, is promoted or ends (before the
    /// promotion signal, so the new instance is known before it speaks). A stage that trusts a
    /// sample from one producer only (the ethercat stage a joint command from the planner)
    /// takes it only from a process of that producer's entry; without a roster (no supervisor)
    /// the single-writer QoS of the service is the only guard.
    pub struct Roster as "touchplan.Roster.v1" {
        /// Sample header; `seq` increments with every change.
        pub header: Header,
        /// Entries used in `entries`.
        pub count: u32,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u32,
        /// The stages in start order.
        #[json(count = count)]
        pub entries: [RosterEntry; MAX_STAGES],
    }
}

impl Roster {
    /// The entries in use.
    pub fn entries(&self) -> &[RosterEntry] {
        &self.entries[..(self.count as usize).min(MAX_STAGES)]
    }

    /// The entry of stage `name`.
    pub fn get(&self, name: &str) -> Option<&RosterEntry> {
        self.entries().iter().find(|e| read_name(&e.name) == name)
    }
}

impl RosterEntry {
    /// The stage name.
    pub fn stage_name(&self) -> &str {
        read_name(&self.name)
    }

    /// Whether `pid` is the stage's current instance or its standby.
    pub fn speaks_for(&self, pid: u32) -> bool {
        pid != 0 && (pid == self.pid || pid == self.standby_pid)
    }
}

contract! {
    /// A stage's health, at least every 10 ms.
    pub struct Heartbeat as "touchplan.Heartbeat.v1" {
        /// `seq` counts heartbeats; `cycle` is the stage's newest cycle.
        pub header: Header,
        /// The stage's name, UTF-8, zero padded.
        #[json(text)]
        pub stage: [u8; STAGE_NAME_LEN],
        /// Process id.
        pub pid: u32,
        /// [`crate::StageState`] code.
        #[json(code = crate::names::STAGE_STATE)]
        pub state: u32,
        /// Stage-specific error code of the last error (0 = none).
        pub error_code: u32,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u32,
        /// Cycles done.
        pub cycles: u64,
        /// Deadline misses since start.
        pub deadline_misses: u64,
        /// Compute time of the last cycle (ns).
        pub last_compute_ns: u64,
        /// Worst compute time since start (ns).
        pub worst_compute_ns: u64,
    }
}

contract! {
    /// One key expression the Zenoh bridge publishes on (inside [`BridgeStatus`]).
    pub struct BridgeKey as "touchplan.BridgeKey.v1" {
        /// `<topic key>:<encoding>` (`joint_state:json`, `joint_state:ros2`), UTF-8, zero padded.
        #[json(text)]
        pub name: [u8; STAGE_NAME_LEN],
        /// The configured rate limit (Hz; 0 = every sample).
        pub rate_hz: f64,
        /// Samples put on this key.
        pub published: u64,
        /// Samples dropped for this key: the bridge's bounded queue was full (a slow network
        /// or peer); the pipeline never waits for it.
        pub dropped: u64,
        /// Samples of the topic read from iceoryx2 but not due under the rate limit.
        pub skipped: u64,
    }
}

contract! {
    /// The Zenoh bridge's counters (bridge stage, every 100 ms): what it published, dropped and
    /// refused. `touchplan status` shows them.
    pub struct BridgeStatus as "touchplan.BridgeStatus.v1" {
        /// Sample header.
        pub header: Header,
        /// Entries used in `keys`.
        pub count: u32,
        /// Zenoh sessions (peers and routers) connected right now.
        pub peers: u32,
        /// Samples put on Zenoh, every key.
        pub published: u64,
        /// Samples dropped (bridge queue full), every key.
        pub dropped: u64,
        /// Samples the bridge's own iceoryx2 queues lost (gaps in the sequence numbers).
        pub lost: u64,
        /// Remote writes received (any key under the namespace).
        pub remote_writes: u64,
        /// Remote writes refused: not writable, malformed, or the inbound queue full.
        pub rejected: u64,
        /// Goals relayed to `planner/goal`.
        pub goals_relayed: u64,
        /// Acknowledgements published back.
        pub acks: u64,
        /// Per key, in configuration order.
        #[json(count = count)]
        pub keys: [BridgeKey; MAX_BRIDGE_KEYS],
    }
}

impl BridgeKey {
    /// The key's name (`joint_state:json`).
    pub fn key_name(&self) -> &str {
        read_text(&self.name)
    }
}

impl BridgeStatus {
    /// The keys in use.
    pub fn keys(&self) -> &[BridgeKey] {
        &self.keys[..(self.count as usize).min(MAX_BRIDGE_KEYS)]
    }
}

contract! {
    /// The supervisor's dead-man refresh of the power relay.
    pub struct PowerCommand as "touchplan.PowerCommand.v1" {
        /// `seq` increments with every refresh.
        pub header: Header,
        /// 1 = energize (and keep energized), 0 = cut now.
        pub energize: u32,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u32,
        /// The relay drops when no refresh arrives within this time (ns).
        pub timeout_ns: u64,
    }
}

contract! {
    /// The power relay's state, published by whoever drives the relay (sim or GPIO).
    pub struct RelayState as "touchplan.RelayState.v1" {
        /// Sample header.
        pub header: Header,
        /// 1 = energized.
        pub energized: u32,
        /// Why it is off: [`RelayState::CUT_COMMANDED`] and the others; 0 while energized.
        #[json(code = crate::names::RELAY_REASON)]
        pub reason: u32,
        /// `t_produced_ns` of the last refresh seen.
        pub last_refresh_ns: u64,
    }
}

contract! {
    /// One stage as the supervisor sees it (inside [`ControlResponse`]).
    pub struct StageStatus as "touchplan.StageStatus.v2" {
        /// The stage's name from the launch file, UTF-8, zero padded.
        #[json(text)]
        pub name: [u8; STAGE_NAME_LEN],
        /// Process id of the current instance (0 = not running).
        pub pid: u32,
        /// [`crate::StageState`] code from its newest heartbeat (0 = none yet).
        #[json(code = crate::names::STAGE_STATE)]
        pub state: u32,
        /// Restarts since the supervisor started.
        pub restarts: u32,
        /// Stage-specific error code from its newest heartbeat.
        pub error_code: u32,
        /// Process id of its warm standby (0 = none).
        pub standby_pid: u32,
        /// Heartbeats naming this stage from a process that is not its instance, ignored.
        pub forged: u32,
        /// Cycles done (newest heartbeat).
        pub cycles: u64,
        /// Deadline misses since the instance started (newest heartbeat).
        pub deadline_misses: u64,
        /// Worst compute time of the instance (ns).
        pub worst_compute_ns: u64,
        /// Time since the instance was started (ns; 0 = not running).
        pub uptime_ns: u64,
        /// The supervisor's last note about the stage (why it ended, ...), UTF-8, zero padded.
        #[json(text)]
        pub last_error: [u8; CONTROL_TEXT_LEN],
    }
}

contract! {
    /// A request to the running supervisor (`touchplan status | stop | restart STAGE`).
    pub struct ControlRequest as "touchplan.ControlRequest.v1" {
        /// [`ControlRequest::STATUS`], [`ControlRequest::STOP`] or [`ControlRequest::RESTART`].
        #[json(code = crate::names::CONTROL_OP)]
        pub op: u32,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u32,
        /// The stage an operation is about (RESTART), UTF-8, zero padded.
        #[json(text)]
        pub stage: [u8; STAGE_NAME_LEN],
    }
}

impl ControlRequest {
    /// Answer with the table of stages.
    pub const STATUS: u32 = 1;
    /// Cut power, stop every stage in reverse order and exit.
    pub const STOP: u32 = 2;
    /// Restart one stage (SIGTERM, then SIGKILL after the stop timeout; then start it again).
    pub const RESTART: u32 = 3;
    /// Clear a latched power cut and energize again (`touchplan power on`): accepted only when
    /// every stage is up and none reports Fault (an EtherCAT stage holding its drives disabled
    /// after a bus loss reports Degraded and is waiting for exactly this).
    pub const POWER_ON: u32 = 4;
}

contract! {
    /// The supervisor's answer to a [`ControlRequest`]: always the table of stages.
    pub struct ControlResponse as "touchplan.ControlResponse.v2" {
        /// 1 = the request was accepted.
        pub ok: u32,
        /// Entries used in `stages`.
        pub count: u32,
        /// Process id of the supervisor.
        pub supervisor_pid: u32,
        /// 1 = the supervisor commands the relay energized.
        pub energized: u32,
        /// [`crate::StageState`] code of the supervisor itself.
        #[json(code = crate::names::STAGE_STATE)]
        pub state: u32,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u32,
        /// Time since the supervisor started (ns).
        pub uptime_ns: u64,
        /// The largest gap between two energizing refreshes of the power relay so far (ns).
        pub max_refresh_gap_ns: u64,
        /// What happened, or why the request was refused, UTF-8, zero padded.
        #[json(text)]
        pub message: [u8; CONTROL_TEXT_LEN],
        /// The stages in start order.
        #[json(count = count)]
        pub stages: [StageStatus; MAX_STAGES],
    }
}

impl RelayState {
    /// Never energized since start.
    pub const CUT_INITIAL: u32 = 1;
    /// The supervisor commanded the cut.
    pub const CUT_COMMANDED: u32 = 2;
    /// The dead-man timeout expired.
    pub const CUT_TIMEOUT: u32 = 3;
}

contract! {
    /// Output process data of one drive (main device -> drive), CiA 402 objects.
    pub struct DriveOutputs as "touchplan.DriveOutputs.v1" {
        /// 0x6040 controlword.
        pub controlword: u16,
        /// 0x6060 modes of operation (8 = CSP, 9 = CSV).
        #[json(code = crate::names::CIA402_MODE)]
        pub mode: i8,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u8,
        /// 0x607A target position (counts).
        pub target_position: i32,
        /// 0x60FF target velocity (counts/s).
        pub target_velocity: i32,
    }
}

contract! {
    /// Input process data of one drive (drive -> main device), CiA 402 objects.
    pub struct DriveInputs as "touchplan.DriveInputs.v1" {
        /// 0x6041 statusword.
        pub statusword: u16,
        /// 0x6061 modes of operation display.
        #[json(code = crate::names::CIA402_MODE)]
        pub mode_display: i8,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u8,
        /// 0x6064 position actual value (counts).
        pub position_actual: i32,
        /// 0x606C velocity actual value (counts/s).
        pub velocity_actual: i32,
        /// 0x603F error code (0 = none).
        pub error_code: u16,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad2: u16,
    }
}

contract! {
    /// The outputs of one bus exchange (ethercat stage -> sim stage): one per 1 ms cycle.
    pub struct ProcessDataOut as "touchplan.ProcessDataOut.v1" {
        /// `cycle` = the exchange's tick.
        pub header: Header,
        /// Number of drives.
        pub count: u32,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u32,
        /// Per drive, in bus order.
        #[json(count = count)]
        pub drives: [DriveOutputs; MAX_JOINTS],
    }
}

contract! {
    /// The inputs of one bus exchange (sim stage -> ethercat stage).
    pub struct ProcessDataIn as "touchplan.ProcessDataIn.v1" {
        /// `cycle` = the cycle of the request answered.
        pub header: Header,
        /// Number of drives.
        pub count: u32,
        /// Working counter (as EtherCAT would count it: 3 per drive for a read-write PDO).
        pub working_counter: u16,
        /// [`ProcessDataIn::POWERED`].
        #[json(flags = crate::names::PROCESS_DATA_IN_FLAGS)]
        pub flags: u16,
        /// Per drive, in bus order.
        #[json(count = count)]
        pub drives: [DriveInputs; MAX_JOINTS],
    }
}

impl ProcessDataIn {
    /// The drives have power (the relay is energized).
    pub const POWERED: u16 = 1;
}

contract! {
    /// A command to the simulator: loads, fault injection. Ignored on target.
    pub struct SimControl as "touchplan.SimControl.v1" {
        /// Sample header.
        pub header: Header,
        /// [`SimControl::COVER_FORCE`] and the other operations.
        #[json(code = crate::names::SIM_CONTROL_OP)]
        pub op: u32,
        /// Operation target (module or drive index).
        pub target: u32,
        /// Operation arguments.
        pub value: [f64; 6],
    }
}

impl SimControl {
    /// Apply an external force on a module's cover: `value[0..3]` force in the module frame (N),
    /// `value[3..6]` point of application in the module frame (m).
    pub const COVER_FORCE: u32 = 1;
    /// Remove the external cover force.
    pub const CLEAR_COVER_FORCE: u32 = 2;
    /// Drop CAN frames with probability `value[0]`.
    pub const CAN_DROP: u32 = 3;
    /// Corrupt one byte of CAN frames with probability `value[0]`.
    pub const CAN_CORRUPT: u32 = 4;
    /// Stall the CAN bus (`value[0]` != 0) or resume it.
    pub const CAN_STALL: u32 = 5;
    /// Raise a fault in drive `target`.
    pub const DRIVE_FAULT: u32 = 6;
    /// Clear every injected fault.
    pub const CLEAR_FAULTS: u32 = 7;
    /// Enable (`value[0]` != 0) or disable the elastic obstacle of the scene.
    pub const OBSTACLE: u32 = 8;
    /// Lose the next `value[0]` bus exchanges (1 ..= 60000): the drives keep their last outputs,
    /// the ethercat stage gets no answer (an EtherCAT exchange timeout). Past the drives'
    /// process-data watchdog they fault.
    pub const EXCHANGE_STALL: u32 = 9;
    /// From now on drive `target`'s position actual reads `value[0]` (joint units) off the
    /// joint's true position (an encoder fault: a joint state out of its limits); 0 clears.
    pub const ENCODER_OFFSET: u32 = 10;
}

contract! {
    /// The simulator's drive-side check of every exchange it took: what a real drive would see
    /// and a safety monitor on the bus would flag. Published by the sim stage (`sim/drive_guard`)
    /// at least every 10 exchanges and whenever a count changes; the end-to-end tests assert that
    /// the violation counts stay zero through every fault they inject.
    pub struct DriveGuard as "touchplan.DriveGuard.v1" {
        /// `cycle` = the newest exchange's cycle.
        pub header: Header,
        /// Exchanges taken (answered or lost).
        pub exchanges: u64,
        /// Exchanges left unanswered on purpose (`SimControl::EXCHANGE_STALL`).
        pub lost: u64,
        /// Drive outputs with a target velocity beyond the drive's `max_velocity` (one per drive
        /// and exchange).
        pub over_velocity: u64,
        /// Drive outputs in cyclic synchronous position whose target lies outside the drive's
        /// range (one per drive and exchange).
        pub outside_range: u64,
        /// Drive outputs in cyclic synchronous position whose target jumps farther than
        /// `max_velocity * dt` from the previous target (one per drive and exchange).
        pub position_jumps: u64,
        /// Number of drives.
        pub count: u32,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u32,
        /// Per drive, the largest |target velocity| seen while powered (joint units / s).
        #[json(count = count)]
        pub peak_velocity: [f64; MAX_JOINTS],
        /// Per drive, its `max_velocity` (joint units / s).
        #[json(count = count)]
        pub max_velocity: [f64; MAX_JOINTS],
    }
}

impl DriveGuard {
    /// The sum of every violation count.
    pub fn violations(&self) -> u64 {
        self.over_velocity + self.outside_range + self.position_jumps
    }
}

/// Writes `name` into a zero-padded fixed-size field, truncated at a UTF-8 boundary.
pub fn write_name(dst: &mut [u8; STAGE_NAME_LEN], name: &str) {
    write_text(dst, name);
}

/// Reads a zero-padded name written by [`write_name`] (up to the first invalid UTF-8 byte).
pub fn read_name(src: &[u8; STAGE_NAME_LEN]) -> &str {
    read_text(src)
}

impl Heartbeat {
    /// The stage name.
    pub fn stage_name(&self) -> &str {
        read_name(&self.stage)
    }
}

/// Writes `text` into a zero-padded fixed-size field, truncated at a UTF-8 boundary.
pub fn write_text<const N: usize>(dst: &mut [u8; N], text: &str) {
    *dst = [0; N];
    let mut end = text.len().min(N);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    dst[..end].copy_from_slice(&text.as_bytes()[..end]);
}

/// Reads a zero-padded text written by [`write_text`] (up to the first invalid UTF-8 byte).
pub fn read_text<const N: usize>(src: &[u8; N]) -> &str {
    let end = src.iter().position(|&b| b == 0).unwrap_or(N);
    match core::str::from_utf8(&src[..end]) {
        Ok(s) => s,
        Err(e) => core::str::from_utf8(&src[..e.valid_up_to()]).unwrap_or(""),
    }
}

impl StageStatus {
    /// The stage name.
    pub fn stage_name(&self) -> &str {
        read_name(&self.name)
    }
    /// The last note.
    pub fn last_error(&self) -> &str {
        read_text(&self.last_error)
    }
}

impl ControlRequest {
    /// A request for `op` about `stage` ("" for none).
    pub fn new(op: u32, stage: &str) -> Self {
        let mut r = Self {
            op,
            ..Default::default()
        };
        write_name(&mut r.stage, stage);
        r
    }
    /// The stage name.
    pub fn stage_name(&self) -> &str {
        read_name(&self.stage)
    }
}

impl ControlResponse {
    /// The message.
    pub fn message(&self) -> &str {
        read_text(&self.message)
    }
    /// The stages in use.
    pub fn stages(&self) -> &[StageStatus] {
        &self.stages[..(self.count as usize).min(MAX_STAGES)]
    }
}
