//! The supervisor and stage bookkeeping: [`Roster`], [`Heartbeat`], [`PowerCommand`],
//! [`RelayState`], [`StageStatus`], the control service ([`ControlRequest`],
//! [`ControlResponse`]).

use super::*;
use crate::contract::contract;
use iceoryx2::prelude::ZeroCopySend;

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

impl Heartbeat {
    /// The stage name.
    pub fn stage_name(&self) -> &str {
        read_name(&self.stage)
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
