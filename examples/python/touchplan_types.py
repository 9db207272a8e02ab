"""touchplan's sample types as ctypes structures, for clients written in Python.

Generated from touchplan's topic registry (ipc/src/registry.rs) by
``cargo run -p touchplan-ipc --bin touchplan-ipc-layout -- --python``; do not edit.
Field for field as in ``ipc/LAYOUT.md``: every type is ``#[repr(C)]``, little-endian, without
implicit padding, so ctypes' natural alignment gives the same offsets. Each type carries its
iceoryx2 type name ``touchplan.<Name>.v<N>`` through a ``type_name()`` classmethod, which is
where the iceoryx2 Python package (``iceoryx2.get_type_name``) looks for it; a different name or
size makes iceoryx2 refuse the service with an incompatible-types error.

``TOPICS`` and ``EVENTS`` list every service with its QoS; the flag and code tables are classes
(``StageState.RUNNING``), and a type's own flags and codes are also its class attributes
(``JointState.POWERED``). Sizes are asserted at import; ``check_layout.py`` checks every field's
offset and size against ``ipc/LAYOUT.md``.

This module needs only the standard library (no iceoryx2), so the layout check runs anywhere.
"""

import ctypes
import sys

if sys.byteorder != "little":
    raise ImportError("touchplan samples are little-endian; this host is not")

MAX_JOINTS = 16
MAX_CONTACTS = 4
MAX_WAYPOINTS = 16
STAGE_NAME_LEN = 32
CONTROL_TEXT_LEN = 96
MAX_STAGES = 16
CAN_MAX_DATA = 64
MAX_BRIDGE_KEYS = 8

u8 = ctypes.c_uint8
i8 = ctypes.c_int8
u16 = ctypes.c_uint16
i16 = ctypes.c_int16
u32 = ctypes.c_uint32
i32 = ctypes.c_int32
u64 = ctypes.c_uint64
i64 = ctypes.c_int64
f64 = ctypes.c_double


class _Contract(ctypes.Structure):
    """A contract type: a ``ctypes.Structure`` with an iceoryx2 type name."""

    _type_name_ = ""
    _size_ = 0

    @classmethod
    def type_name(cls) -> str:
        """The iceoryx2 type name, verbatim as the Rust side declares it."""
        return cls._type_name_

    def set_text(self, field: str, text: str) -> None:
        """Writes a zero-padded UTF-8 text field (truncated at a UTF-8 boundary)."""
        desc = getattr(type(self), field)
        raw = text.encode("utf-8")[: desc.size].decode("utf-8", "ignore").encode("utf-8")
        at = ctypes.addressof(self) + desc.offset
        ctypes.memset(at, 0, desc.size)
        ctypes.memmove(at, raw, len(raw))

    def get_text(self, field: str) -> str:
        """Reads a zero-padded UTF-8 text field."""
        return bytes(getattr(self, field)).split(b"\0", 1)[0].decode("utf-8", "replace")

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(f'{n}={getattr(self, n)!r}' for n, _ in self._fields_)})"


class CanFrameFlags:
    """Codes of CanFrame.flags."""

    EXTENDED = 1
    RTR = 2
    ERROR = 4
    FD = 8
    NAMES = {1: "extended", 2: "rtr", 4: "error", 8: "fd"}


class TactileSampleFlags:
    """Codes of TactileSample.flags."""

    VALID = 1
    SATURATED = 2
    STALE = 4
    GRAVITY_COMPENSATED = 8
    ORIENTATION_STALE = 16
    NAMES = {1: "valid", 2: "saturated", 4: "stale", 8: "gravity_compensated", 16: "orientation_stale"}


class ContactFlags:
    """Codes of Contact.flags."""

    VALID = 1
    STALE = 2
    THRESHOLD_APPLIED = 4
    IN_CONTACT = 8
    SATURATED = 16
    NAMES = {1: "valid", 2: "stale", 4: "threshold_applied", 8: "in_contact", 16: "saturated"}


class JointStateFlags:
    """Codes of JointState.flags."""

    POWERED = 1
    ENABLED = 2
    HOLDING = 4
    CLAMPED = 8
    FAULT = 16
    INPUTS_STALE = 256
    BUS_LOST = 512
    ENABLE_INHIBITED = 1024
    LOCKSTEP_LATE = 2048
    NAMES = {1: "powered", 2: "enabled", 4: "holding", 8: "clamped", 16: "fault", 256: "inputs_stale", 512: "bus_lost", 1024: "enable_inhibited", 2048: "lockstep_late"}


class JointCommandMode:
    """Codes of JointCommand.mode: cyclic synchronous velocity or position."""

    VELOCITY = 1
    POSITION = 2
    NAMES = {1: "velocity", 2: "position"}


class PlannerStatusFlags:
    """Codes of PlannerStatus.flags."""

    CONTACT_STALE = 1
    LIMITER_ACTIVE = 2
    TASK_RELAXED = 4
    TRAJECTORY_DONE = 8
    GOAL_RESUMED = 16
    NAMES = {1: "contact_stale", 2: "limiter_active", 4: "task_relaxed", 8: "trajectory_done", 16: "goal_resumed"}


class ControllerKind:
    """Codes of PlannerStatus.controller: the planner's active controller."""

    BASELINE = 0
    GRADIENT = 1
    NULLSPACE = 2
    TASKSPACE = 3
    JOINTSPACE = 4
    COMBINED = 5
    NAMES = {0: "baseline", 1: "gradient", 2: "nullspace", 3: "taskspace", 4: "jointspace", 5: "combined"}


class GoalState:
    """Codes of where a goal stands (PlannerStatus.goal_state, ActiveGoal.state)."""

    NONE = 0
    ACTIVE = 1
    DONE = 2
    NAMES = {0: "none", 1: "active", 2: "done"}


class GoalRefusal:
    """Codes of why a goal was refused (PlannerStatus.refusal)."""

    NONE = 0
    COUNT = 1
    NOT_FINITE = 2
    OUT_OF_REACH = 3
    OUTSIDE_WORKSPACE = 4
    IN_COLLISION = 5
    SPEED = 6
    DURATION = 7
    TOO_FAST = 8
    PATH = 9
    NAMES = {0: "none", 1: "count", 2: "not_finite", 3: "out_of_reach", 4: "outside_workspace", 5: "in_collision", 6: "speed", 7: "duration", 8: "too_fast", 9: "path"}


class StageState:
    """Codes of a stage's state (Heartbeat.state, StageStatus.state, ControlResponse.state)."""

    STARTING = 0
    READY = 1
    RUNNING = 2
    DEGRADED = 3
    FAULT = 4
    STOPPING = 5
    NAMES = {0: "starting", 1: "ready", 2: "running", 3: "degraded", 4: "fault", 5: "stopping"}


class RelayReason:
    """Codes of RelayState.reason: why the relay is off (none while energized)."""

    NONE = 0
    CUT_INITIAL = 1
    CUT_COMMANDED = 2
    CUT_TIMEOUT = 3
    NAMES = {0: "none", 1: "cut_initial", 2: "cut_commanded", 3: "cut_timeout"}


class ControlOp:
    """Codes of ControlRequest.op."""

    STATUS = 1
    STOP = 2
    RESTART = 3
    NAMES = {1: "status", 2: "stop", 3: "restart"}


class Cia402Mode:
    """Codes of CiA 402 modes of operation (DriveOutputs.mode, DriveInputs.mode_display)."""

    NONE = 0
    PROFILE_POSITION = 1
    PROFILE_VELOCITY = 3
    PROFILE_TORQUE = 4
    HOMING = 6
    CSP = 8
    CSV = 9
    CST = 10
    NAMES = {0: "none", 1: "profile_position", 3: "profile_velocity", 4: "profile_torque", 6: "homing", 8: "csp", 9: "csv", 10: "cst"}


class ProcessDataInFlags:
    """Codes of ProcessDataIn.flags."""

    POWERED = 1
    NAMES = {1: "powered"}


class SimControlOp:
    """Codes of SimControl.op: loads and fault injection."""

    COVER_FORCE = 1
    CLEAR_COVER_FORCE = 2
    CAN_DROP = 3
    CAN_CORRUPT = 4
    CAN_STALL = 5
    DRIVE_FAULT = 6
    CLEAR_FAULTS = 7
    OBSTACLE = 8
    EXCHANGE_STALL = 9
    ENCODER_OFFSET = 10
    NAMES = {1: "cover_force", 2: "clear_cover_force", 3: "can_drop", 4: "can_corrupt", 5: "can_stall", 6: "drive_fault", 7: "clear_faults", 8: "obstacle", 9: "exchange_stall", 10: "encoder_offset"}


class Header(_Contract):
    """Carried first by every sample: enough for latency tools to need nothing else."""

    _type_name_ = "touchplan.Header.v1"
    _size_ = 32
    _fields_ = [
        ("seq", u64),
        ("cycle", u64),
        ("t_cycle_ns", u64),
        ("t_produced_ns", u64),
    ]


class JointState(_Contract):
    """The joint state of cycle k, published by the ethercat stage right after the exchange."""

    _type_name_ = "touchplan.JointState.v1"
    _size_ = 360
    _fields_ = [
        ("header", Header),
        ("count", u32),
        ("flags", u32),
        ("position", f64 * MAX_JOINTS),
        ("velocity", f64 * MAX_JOINTS),
        ("statusword", u16 * MAX_JOINTS),
        ("cmd_cycle", u64),
        ("cmd_t_produced_ns", u64),
        ("deadline_misses", u64),
        ("consecutive_misses", u32),
        ("pad", u32),
    ]
    # flags
    POWERED = 1
    ENABLED = 2
    HOLDING = 4
    CLAMPED = 8
    FAULT = 16
    INPUTS_STALE = 256
    BUS_LOST = 512
    ENABLE_INHIBITED = 1024
    LOCKSTEP_LATE = 2048


class DriveOutputs(_Contract):
    """Output process data of one drive (main device -> drive), CiA 402 objects."""

    _type_name_ = "touchplan.DriveOutputs.v1"
    _size_ = 12
    _fields_ = [
        ("controlword", u16),
        ("mode", i8),
        ("pad", u8),
        ("target_position", i32),
        ("target_velocity", i32),
    ]


class ProcessDataOut(_Contract):
    """The outputs of one bus exchange (ethercat stage -> sim stage): one per 1 ms cycle."""

    _type_name_ = "touchplan.ProcessDataOut.v1"
    _size_ = 232
    _fields_ = [
        ("header", Header),
        ("count", u32),
        ("pad", u32),
        ("drives", DriveOutputs * MAX_JOINTS),
    ]


class DriveInputs(_Contract):
    """Input process data of one drive (drive -> main device), CiA 402 objects."""

    _type_name_ = "touchplan.DriveInputs.v1"
    _size_ = 16
    _fields_ = [
        ("statusword", u16),
        ("mode_display", i8),
        ("pad", u8),
        ("position_actual", i32),
        ("velocity_actual", i32),
        ("error_code", u16),
        ("pad2", u16),
    ]


class ProcessDataIn(_Contract):
    """The inputs of one bus exchange (sim stage -> ethercat stage)."""

    _type_name_ = "touchplan.ProcessDataIn.v1"
    _size_ = 296
    _fields_ = [
        ("header", Header),
        ("count", u32),
        ("working_counter", u16),
        ("flags", u16),
        ("drives", DriveInputs * MAX_JOINTS),
    ]
    # flags
    POWERED = 1


class CanFrame(_Contract):
    """One CAN or CAN FD frame, as on the sim CAN bus and in recordings."""

    _type_name_ = "touchplan.CanFrame.v1"
    _size_ = 104
    _fields_ = [
        ("header", Header),
        ("id", u32),
        ("flags", u8),
        ("len", u8),
        ("pad", u8 * 2),
        ("data", u8 * CAN_MAX_DATA),
    ]
    # flags
    EXTENDED = 1
    RTR = 2
    ERROR = 4
    FD = 8


class TactileSample(_Contract):
    """The wrench one tactile module measured, eqs. (1)-(5) of the paper, at sensor rate."""

    _type_name_ = "touchplan.TactileSample.v1"
    _size_ = 272
    _fields_ = [
        ("header", Header),
        ("module", u32),
        ("flags", u32),
        ("reading_counter", u32),
        ("saturated_mask", u32),
        ("bad_frames", u64),
        ("sensor_forces", f64 * 8),
        ("force", f64 * 3),
        ("torque", f64 * 3),
        ("line_point", f64 * 3),
        ("contact_point", f64 * 3),
        ("force_world", f64 * 3),
        ("orientation", f64 * 4),
    ]
    # flags
    VALID = 1
    SATURATED = 2
    STALE = 4
    GRAVITY_COMPENSATED = 8
    ORIENTATION_STALE = 16


class Contact(_Contract):
    """One filtered contact: what the planner's controllers use."""

    _type_name_ = "touchplan.Contact.v1"
    _size_ = 96
    _fields_ = [
        ("module", u32),
        ("flags", u32),
        ("source_seq", u64),
        ("source_t_ns", u64),
        ("force_sen", f64 * 3),
        ("force_p", f64 * 3),
        ("contact_point", f64 * 3),
    ]
    # flags
    VALID = 1
    STALE = 2
    THRESHOLD_APPLIED = 4
    IN_CONTACT = 8
    SATURATED = 16


class ContactForce(_Contract):
    """The contact forces of cycle k, published by the filter stage."""

    _type_name_ = "touchplan.ContactForce.v1"
    _size_ = 424
    _fields_ = [
        ("header", Header),
        ("count", u32),
        ("pad", u32),
        ("contacts", Contact * MAX_CONTACTS),
    ]


class JointCommand(_Contract):
    """The joint command of cycle k, published by the planner; applied at tick k+1."""

    _type_name_ = "touchplan.JointCommand.v1"
    _size_ = 296
    _fields_ = [
        ("header", Header),
        ("count", u32),
        ("mode", u32),
        ("velocity", f64 * MAX_JOINTS),
        ("position", f64 * MAX_JOINTS),
    ]
    # mode
    VELOCITY = 1
    POSITION = 2


class PlannerStatus(_Contract):
    """What the planner did in cycle k, and where its goal stands (the acknowledgement a client
    reads: its goal id as `goal_id` = accepted, as `refused_goal_id` = refused with `refusal`)."""

    _type_name_ = "touchplan.PlannerStatus.v2"
    _size_ = 344
    _fields_ = [
        ("header", Header),
        ("controller", u32),
        ("flags", u32),
        ("active_contacts", u32),
        ("goal_state", u32),
        ("task_error", f64),
        ("w", f64 * 3),
        ("w_d", f64 * 3),
        ("k_n", f64 * MAX_CONTACTS),
        ("u_n", f64 * MAX_CONTACTS),
        ("force", f64 * MAX_CONTACTS),
        ("t_t", f64 * MAX_CONTACTS),
        ("q_dot_sq", f64),
        ("compute_ns", u64),
        ("goal_id", u64),
        ("goal_reached", u32),
        ("refusal", u32),
        ("goal_progress", f64),
        ("refused_goal_id", u64),
        ("refused_goals", u64),
        ("stiffness", f64 * MAX_CONTACTS),
        ("stiffness_valid", u32),
        ("pad", u32),
        ("contact_cycle", u64),
        ("contact_age_ns", u64),
    ]
    # flags
    CONTACT_STALE = 1
    LIMITER_ACTIVE = 2
    TASK_RELAXED = 4
    TRAJECTORY_DONE = 8
    GOAL_RESUMED = 16


class TaskGoal(_Contract):
    """A task-space goal: replaces the planner's trajectory at run time."""

    _type_name_ = "touchplan.TaskGoal.v1"
    _size_ = 568
    _fields_ = [
        ("header", Header),
        ("goal_id", u64),
        ("count", u32),
        ("flags", u32),
        ("max_speed", f64),
        ("waypoints", (f64 * 3) * MAX_WAYPOINTS),
        ("durations", f64 * MAX_WAYPOINTS),
    ]


class ActiveGoal(_Contract):
    """The goal the planner follows and how far it got. The planner publishes it on
    `planner/active_goal` whenever it changes (a goal accepted or refused, a way-point reached,
    the goal done); the supervisor keeps the newest one of the current planner instance and
    hands it on `supervisor/active_goal` to the next instance, which continues the same
    trajectory from the measured pose: a goal outlives the planner instance that follows it."""

    _type_name_ = "touchplan.ActiveGoal.v1"
    _size_ = 616
    _fields_ = [
        ("header", Header),
        ("state", u32),
        ("reached", u32),
        ("handled_t_ns", u64),
        ("goal", TaskGoal),
    ]


class RosterEntry(_Contract):
    """One stage instance the supervisor started (inside [`Roster`])."""

    _type_name_ = "touchplan.RosterEntry.v1"
    _size_ = 40
    _fields_ = [
        ("name", u8 * STAGE_NAME_LEN),
        ("pid", u32),
        ("standby_pid", u32),
    ]


class Roster(_Contract):
    """Which process speaks for which stage: published by the supervisor on `supervisor/roster`
    whenever an instance starts, is promoted or ends (before the promotion signal, so the new
    instance is known before it speaks). A stage that trusts a sample from one producer only
    (the ethercat stage a joint command from the planner) takes it only from a process of that
    producer's entry; without a roster (no supervisor) the single-writer QoS of the service is
    the only guard."""

    _type_name_ = "touchplan.Roster.v1"
    _size_ = 680
    _fields_ = [
        ("header", Header),
        ("count", u32),
        ("pad", u32),
        ("entries", RosterEntry * MAX_STAGES),
    ]


class Heartbeat(_Contract):
    """A stage's health, at least every 10 ms."""

    _type_name_ = "touchplan.Heartbeat.v1"
    _size_ = 112
    _fields_ = [
        ("header", Header),
        ("stage", u8 * STAGE_NAME_LEN),
        ("pid", u32),
        ("state", u32),
        ("error_code", u32),
        ("pad", u32),
        ("cycles", u64),
        ("deadline_misses", u64),
        ("last_compute_ns", u64),
        ("worst_compute_ns", u64),
    ]


class PowerCommand(_Contract):
    """The supervisor's dead-man refresh of the power relay."""

    _type_name_ = "touchplan.PowerCommand.v1"
    _size_ = 48
    _fields_ = [
        ("header", Header),
        ("energize", u32),
        ("pad", u32),
        ("timeout_ns", u64),
    ]


class RelayState(_Contract):
    """The power relay's state, published by whoever drives the relay (sim or GPIO)."""

    _type_name_ = "touchplan.RelayState.v1"
    _size_ = 48
    _fields_ = [
        ("header", Header),
        ("energized", u32),
        ("reason", u32),
        ("last_refresh_ns", u64),
    ]


class SimControl(_Contract):
    """A command to the simulator: loads, fault injection. Ignored on target."""

    _type_name_ = "touchplan.SimControl.v1"
    _size_ = 88
    _fields_ = [
        ("header", Header),
        ("op", u32),
        ("target", u32),
        ("value", f64 * 6),
    ]
    # op
    COVER_FORCE = 1
    CLEAR_COVER_FORCE = 2
    CAN_DROP = 3
    CAN_CORRUPT = 4
    CAN_STALL = 5
    DRIVE_FAULT = 6
    CLEAR_FAULTS = 7
    OBSTACLE = 8
    EXCHANGE_STALL = 9
    ENCODER_OFFSET = 10


class DriveGuard(_Contract):
    """The simulator's drive-side check of every exchange it took: what a real drive would see
    and a safety monitor on the bus would flag. Published by the sim stage (`sim/drive_guard`)
    at least every 10 exchanges and whenever a count changes; the end-to-end tests assert that
    the violation counts stay zero through every fault they inject."""

    _type_name_ = "touchplan.DriveGuard.v1"
    _size_ = 336
    _fields_ = [
        ("header", Header),
        ("exchanges", u64),
        ("lost", u64),
        ("over_velocity", u64),
        ("outside_range", u64),
        ("position_jumps", u64),
        ("count", u32),
        ("pad", u32),
        ("peak_velocity", f64 * MAX_JOINTS),
        ("max_velocity", f64 * MAX_JOINTS),
    ]


class BridgeKey(_Contract):
    """One key expression the Zenoh bridge publishes on (inside [`BridgeStatus`])."""

    _type_name_ = "touchplan.BridgeKey.v1"
    _size_ = 64
    _fields_ = [
        ("name", u8 * STAGE_NAME_LEN),
        ("rate_hz", f64),
        ("published", u64),
        ("dropped", u64),
        ("skipped", u64),
    ]


class BridgeStatus(_Contract):
    """The Zenoh bridge's counters (bridge stage, every 100 ms): what it published, dropped and
    refused. `touchplan status` shows them."""

    _type_name_ = "touchplan.BridgeStatus.v1"
    _size_ = 608
    _fields_ = [
        ("header", Header),
        ("count", u32),
        ("peers", u32),
        ("published", u64),
        ("dropped", u64),
        ("lost", u64),
        ("remote_writes", u64),
        ("rejected", u64),
        ("goals_relayed", u64),
        ("acks", u64),
        ("keys", BridgeKey * MAX_BRIDGE_KEYS),
    ]


class ClockTick(_Contract):
    """A phase of a lockstep cycle, from the cycle master (`clock/tick`, with its event)."""

    _type_name_ = "touchplan.ClockTick.v1"
    _size_ = 40
    _fields_ = [
        ("header", Header),
        ("phase", u32),
        ("period_ns", u32),
    ]


class ClockAck(_Contract):
    """A participant's part of a lockstep cycle is done (`clock/ack`, with its event)."""

    _type_name_ = "touchplan.ClockAck.v1"
    _size_ = 80
    _fields_ = [
        ("header", Header),
        ("phase", u32),
        ("pad", u32),
        ("name", u8 * STAGE_NAME_LEN),
        ("resume_cycle", u64),
    ]


class ControlRequest(_Contract):
    """A request to the running supervisor (`touchplan status | stop | restart STAGE`)."""

    _type_name_ = "touchplan.ControlRequest.v1"
    _size_ = 40
    _fields_ = [
        ("op", u32),
        ("pad", u32),
        ("stage", u8 * STAGE_NAME_LEN),
    ]


class StageStatus(_Contract):
    """One stage as the supervisor sees it (inside [`ControlResponse`])."""

    _type_name_ = "touchplan.StageStatus.v2"
    _size_ = 184
    _fields_ = [
        ("name", u8 * STAGE_NAME_LEN),
        ("pid", u32),
        ("state", u32),
        ("restarts", u32),
        ("error_code", u32),
        ("standby_pid", u32),
        ("forged", u32),
        ("cycles", u64),
        ("deadline_misses", u64),
        ("worst_compute_ns", u64),
        ("uptime_ns", u64),
        ("last_error", u8 * CONTROL_TEXT_LEN),
    ]


class ControlResponse(_Contract):
    """The supervisor's answer to a [`ControlRequest`]: always the table of stages."""

    _type_name_ = "touchplan.ControlResponse.v2"
    _size_ = 3080
    _fields_ = [
        ("ok", u32),
        ("count", u32),
        ("supervisor_pid", u32),
        ("energized", u32),
        ("state", u32),
        ("pad", u32),
        ("uptime_ns", u64),
        ("max_refresh_gap_ns", u64),
        ("message", u8 * CONTROL_TEXT_LEN),
        ("stages", StageStatus * MAX_STAGES),
    ]


#: Every contract type, by its Rust name.
CONTRACT_TYPES = {
    "Header": Header,
    "JointState": JointState,
    "DriveOutputs": DriveOutputs,
    "ProcessDataOut": ProcessDataOut,
    "DriveInputs": DriveInputs,
    "ProcessDataIn": ProcessDataIn,
    "CanFrame": CanFrame,
    "TactileSample": TactileSample,
    "Contact": Contact,
    "ContactForce": ContactForce,
    "JointCommand": JointCommand,
    "PlannerStatus": PlannerStatus,
    "TaskGoal": TaskGoal,
    "ActiveGoal": ActiveGoal,
    "RosterEntry": RosterEntry,
    "Roster": Roster,
    "Heartbeat": Heartbeat,
    "PowerCommand": PowerCommand,
    "RelayState": RelayState,
    "SimControl": SimControl,
    "DriveGuard": DriveGuard,
    "BridgeKey": BridgeKey,
    "BridgeStatus": BridgeStatus,
    "ClockTick": ClockTick,
    "ClockAck": ClockAck,
    "ControlRequest": ControlRequest,
    "StageStatus": StageStatus,
    "ControlResponse": ControlResponse,
}

#: Every publish-subscribe service: key -> name below the namespace, payload, QoS, producer
#: (a stage's name; None: any client may publish).
TOPICS = {
    "joint_state": {"suffix": "ethercat/joint_state", "type": JointState, "max_publishers": 1, "history": 1, "buffer": 16, "producer": "ethercat"},
    "process_data_out": {"suffix": "bus/process_data_out", "type": ProcessDataOut, "max_publishers": 1, "history": 0, "buffer": 2, "producer": "ethercat"},
    "process_data_in": {"suffix": "bus/process_data_in", "type": ProcessDataIn, "max_publishers": 1, "history": 0, "buffer": 2, "producer": "sim"},
    "can_bus": {"suffix": "bus/can", "type": CanFrame, "max_publishers": 4, "history": 0, "buffer": 64, "producer": None},
    "tactile": {"suffix": "tactile/sample", "type": TactileSample, "max_publishers": 1, "history": 1, "buffer": 16, "producer": "tactile"},
    "contact_force": {"suffix": "filter/contact_force", "type": ContactForce, "max_publishers": 1, "history": 1, "buffer": 16, "producer": "filter"},
    "joint_command": {"suffix": "planner/joint_command", "type": JointCommand, "max_publishers": 1, "history": 1, "buffer": 16, "producer": "planner"},
    "planner_status": {"suffix": "planner/status", "type": PlannerStatus, "max_publishers": 1, "history": 1, "buffer": 16, "producer": "planner"},
    "task_goal": {"suffix": "planner/goal", "type": TaskGoal, "max_publishers": 4, "history": 1, "buffer": 8, "producer": None},
    "active_goal": {"suffix": "planner/active_goal", "type": ActiveGoal, "max_publishers": 1, "history": 1, "buffer": 8, "producer": "planner"},
    "kept_goal": {"suffix": "supervisor/active_goal", "type": ActiveGoal, "max_publishers": 1, "history": 1, "buffer": 4, "producer": "supervisor"},
    "roster": {"suffix": "supervisor/roster", "type": Roster, "max_publishers": 1, "history": 1, "buffer": 4, "producer": "supervisor"},
    "heartbeat": {"suffix": "health/heartbeat", "type": Heartbeat, "max_publishers": 16, "history": 0, "buffer": 256, "producer": None},
    "power_command": {"suffix": "power/command", "type": PowerCommand, "max_publishers": 1, "history": 1, "buffer": 16, "producer": "supervisor"},
    "relay_state": {"suffix": "power/relay", "type": RelayState, "max_publishers": 1, "history": 1, "buffer": 16, "producer": None},
    "sim_control": {"suffix": "sim/control", "type": SimControl, "max_publishers": 8, "history": 0, "buffer": 32, "producer": None},
    "drive_guard": {"suffix": "sim/drive_guard", "type": DriveGuard, "max_publishers": 1, "history": 1, "buffer": 16, "producer": "sim"},
    "bridge_status": {"suffix": "bridge/status", "type": BridgeStatus, "max_publishers": 1, "history": 1, "buffer": 4, "producer": "bridge"},
    "clock": {"suffix": "clock/tick", "type": ClockTick, "max_publishers": 1, "history": 1, "buffer": 16, "producer": "ethercat"},
    "clock_ack": {"suffix": "clock/ack", "type": ClockAck, "max_publishers": 16, "history": 0, "buffer": 64, "producer": None},
}

#: Every event service: name below the namespace -> limits.
EVENTS = {
    "ethercat/cycle": {"max_notifiers": 1, "max_listeners": 16},
    "bus/process_data_out/event": {"max_notifiers": 1, "max_listeners": 4},
    "bus/process_data_in/event": {"max_notifiers": 1, "max_listeners": 4},
    "bus/can/event": {"max_notifiers": 4, "max_listeners": 8},
    "filter/contact_force/event": {"max_notifiers": 1, "max_listeners": 8},
    "clock/tick/event": {"max_notifiers": 1, "max_listeners": 16},
    "clock/ack/event": {"max_notifiers": 16, "max_listeners": 4},
}

for _cls in CONTRACT_TYPES.values():
    assert ctypes.sizeof(_cls) == _cls._size_, (
        f"{_cls.__name__}: ctypes size {ctypes.sizeof(_cls)} != {_cls._size_} of ipc/LAYOUT.md"
    )
    assert _cls._type_name_.startswith(f"touchplan.{_cls.__name__}.v"), _cls.__name__
del _cls
