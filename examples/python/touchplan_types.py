"""touchplan's sample types as ctypes structures, for stages written in Python.

Field for field from ``ipc/LAYOUT.md`` (generated from the Rust types in ``ipc/src/types.rs``):
every type is ``#[repr(C)]``, little-endian, without implicit padding, so ctypes' natural
alignment gives the same offsets. Each top-level type carries its iceoryx2 type name
``touchplan.<Name>.v<N>`` through a ``type_name()`` classmethod, which is where the iceoryx2
Python package (``iceoryx2.get_type_name``) looks for it; a different name or size makes
iceoryx2 refuse the service with an incompatible-types error.

Sizes are asserted at import; ``check_layout.py`` checks every field's offset and size against
``ipc/LAYOUT.md``.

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
CAN_MAX_DATA = 64

u8 = ctypes.c_uint8
i8 = ctypes.c_int8
u16 = ctypes.c_uint16
u32 = ctypes.c_uint32
i32 = ctypes.c_int32
u64 = ctypes.c_uint64
f64 = ctypes.c_double


class _Contract(ctypes.Structure):
    """A contract type: a ``ctypes.Structure`` with an iceoryx2 type name."""

    _type_name_ = ""
    _size_ = 0

    @classmethod
    def type_name(cls) -> str:
        """The iceoryx2 type name, verbatim as the Rust side declares it."""
        return cls._type_name_

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(f'{n}={getattr(self, n)!r}' for n, _ in self._fields_)})"


class Header(_Contract):
    """Carried first by every sample: seq, cycle, t_cycle_ns, t_produced_ns (CLOCK_MONOTONIC ns)."""

    _type_name_ = "touchplan.Header.v1"
    _size_ = 32
    _fields_ = [
        ("seq", u64),
        ("cycle", u64),
        ("t_cycle_ns", u64),
        ("t_produced_ns", u64),
    ]


class CanFrame(_Contract):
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


class TactileSample(_Contract):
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


class Contact(_Contract):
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


class ContactForce(_Contract):
    _type_name_ = "touchplan.ContactForce.v1"
    _size_ = 424
    _fields_ = [
        ("header", Header),
        ("count", u32),
        ("pad", u32),
        ("contacts", Contact * MAX_CONTACTS),
    ]


class JointState(_Contract):
    """Joint state of cycle k (ethercat stage)."""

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
    INPUTS_STALE = 1 << 8


class JointCommand(_Contract):
    """The joint command of cycle k (planner); header.cycle = the joint state's cycle."""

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
    _type_name_ = "touchplan.PlannerStatus.v2"
    _size_ = 376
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


class TaskGoal(_Contract):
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


class Heartbeat(_Contract):
    """A stage's heartbeat (health/heartbeat, at least every 10 ms; touchplan stages beat every 5 ms)."""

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

    def set_stage_name(self, name: str) -> None:
        """Writes the zero-padded stage name (truncated to 32 bytes at a UTF-8 boundary)."""
        raw = name.encode("utf-8")[:STAGE_NAME_LEN].decode("utf-8", "ignore").encode("utf-8")
        ctypes.memset(ctypes.addressof(self.stage), 0, STAGE_NAME_LEN)
        ctypes.memmove(ctypes.addressof(self.stage), raw, len(raw))

    def stage_name(self) -> str:
        """The stage name."""
        return bytes(self.stage).split(b"\0", 1)[0].decode("utf-8", "replace")


class StageState:
    """Heartbeat ``state`` codes (ipc/src/stage.rs)."""

    STARTING = 0
    READY = 1
    RUNNING = 2
    DEGRADED = 3
    FAULT = 4
    STOPPING = 5


class PowerCommand(_Contract):
    _type_name_ = "touchplan.PowerCommand.v1"
    _size_ = 48
    _fields_ = [
        ("header", Header),
        ("energize", u32),
        ("pad", u32),
        ("timeout_ns", u64),
    ]


class RelayState(_Contract):
    _type_name_ = "touchplan.RelayState.v1"
    _size_ = 48
    _fields_ = [
        ("header", Header),
        ("energized", u32),
        ("reason", u32),
        ("last_refresh_ns", u64),
    ]


class DriveOutputs(_Contract):
    _type_name_ = "touchplan.DriveOutputs.v1"
    _size_ = 12
    _fields_ = [
        ("controlword", u16),
        ("mode", i8),
        ("pad", u8),
        ("target_position", i32),
        ("target_velocity", i32),
    ]


class DriveInputs(_Contract):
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


class ProcessDataOut(_Contract):
    _type_name_ = "touchplan.ProcessDataOut.v1"
    _size_ = 232
    _fields_ = [
        ("header", Header),
        ("count", u32),
        ("pad", u32),
        ("drives", DriveOutputs * MAX_JOINTS),
    ]


class ProcessDataIn(_Contract):
    _type_name_ = "touchplan.ProcessDataIn.v1"
    _size_ = 296
    _fields_ = [
        ("header", Header),
        ("count", u32),
        ("working_counter", u16),
        ("flags", u16),
        ("drives", DriveInputs * MAX_JOINTS),
    ]


class SimControl(_Contract):
    _type_name_ = "touchplan.SimControl.v1"
    _size_ = 88
    _fields_ = [
        ("header", Header),
        ("op", u32),
        ("target", u32),
        ("value", f64 * 6),
    ]
    COVER_FORCE = 1
    CLEAR_COVER_FORCE = 2
    CAN_DROP = 3
    CAN_CORRUPT = 4
    CAN_STALL = 5
    DRIVE_FAULT = 6
    CLEAR_FAULTS = 7
    OBSTACLE = 8


#: Every contract type defined here, by its Rust name.
CONTRACT_TYPES = {
    cls.__name__: cls
    for cls in (
        Header,
        CanFrame,
        TactileSample,
        Contact,
        ContactForce,
        JointState,
        JointCommand,
        PlannerStatus,
        TaskGoal,
        Heartbeat,
        PowerCommand,
        RelayState,
        DriveOutputs,
        DriveInputs,
        ProcessDataOut,
        ProcessDataIn,
        SimControl,
    )
}

for _cls in CONTRACT_TYPES.values():
    assert ctypes.sizeof(_cls) == _cls._size_, (
        f"{_cls.__name__}: ctypes size {ctypes.sizeof(_cls)} != {_cls._size_} of ipc/LAYOUT.md"
    )
    assert _cls._type_name_ == f"touchplan.{_cls.__name__}.v1", _cls.__name__
del _cls
