"""touchplan's iceoryx2 conventions for Python stages (iceoryx2 0.10.0 from PyPI).

Mirrors the Rust side (ipc/src/iox.rs, ipc/src/services.rs, runtime/src/stage.rs):

* the private iceoryx2 configuration: root path ``TOUCHPLAN_IOX2_ROOT`` (default
  ``$XDG_RUNTIME_DIR/touchplan/iceoryx2/``, else ``/tmp/touchplan-<uid>/iceoryx2/``; created
  0700, must be ours) and file prefix ``TOUCHPLAN_IOX2_PREFIX`` (default ``tp_``), everything
  else iceoryx2's built-in defaults;
* service names ``<namespace>/<area>/<name>``, namespace from ``TOUCHPLAN_NAMESPACE``
  (default ``touchplan``);
* every service's QoS, exactly as the Rust ``Topic::open`` creates and checks it (a service
  that exists with another QoS is refused, on both sides);
* nodes with iceoryx2's own signal handling off (the stage handles SIGTERM itself).
"""

import os
import re
from dataclasses import dataclass

import iceoryx2 as iox

import touchplan_types as tt

ROOT_ENV = "TOUCHPLAN_IOX2_ROOT"
PREFIX_ENV = "TOUCHPLAN_IOX2_PREFIX"
NAMESPACE_ENV = "TOUCHPLAN_NAMESPACE"
DEFAULT_PREFIX = "tp_"
DEFAULT_NAMESPACE = "touchplan"

#: How often a stage sends its heartbeat (the contract says at least every 10 ms).
HEARTBEAT_PERIOD_NS = 5_000_000

_NAMESPACE = re.compile(r"^[A-Za-z0-9_-]+(/[A-Za-z0-9_-]+)*$")


class ContractError(RuntimeError):
    """A setting or an existing service does not fit touchplan's contract."""


def namespace_from_env() -> str:
    """``TOUCHPLAN_NAMESPACE`` (default ``touchplan``), validated like ``Namespace::new``."""
    ns = os.environ.get(NAMESPACE_ENV) or DEFAULT_NAMESPACE
    if len(ns) > 64 or not _NAMESPACE.match(ns):
        raise ContractError(
            f"invalid namespace {ns!r}: use letters, digits, '-', '_' and '/' (not at the ends)"
        )
    return ns


def default_root() -> str:
    xdg = os.environ.get("XDG_RUNTIME_DIR")
    if xdg:
        return os.path.join(xdg, "touchplan", "iceoryx2")
    return f"/tmp/touchplan-{os.geteuid()}/iceoryx2"


def settings_from_env() -> tuple[str, str]:
    """(root, prefix) as ``IoxSettings::from_env``."""
    root = os.environ.get(ROOT_ENV) or default_root()
    prefix = os.environ.get(PREFIX_ENV) or DEFAULT_PREFIX
    return root, prefix


def ensure_root(root: str) -> None:
    """Creates the root (0700) if needed; it must belong to us; loose bits are tightened."""
    os.makedirs(root, mode=0o700, exist_ok=True)
    st = os.stat(root)
    if st.st_uid != os.geteuid():
        raise ContractError(
            f"iceoryx2 root {root}: owned by uid {st.st_uid}, not by this user (uid {os.geteuid()})"
        )
    if st.st_mode & 0o077:
        os.chmod(root, 0o700)


def config(root: str | None = None, prefix: str | None = None) -> "iox.config.Config":
    """touchplan's iceoryx2 configuration: the defaults with its own root path and prefix."""
    env_root, env_prefix = settings_from_env()
    root = root or env_root
    prefix = prefix or env_prefix
    ensure_root(root)
    if not root.endswith("/"):
        root += "/"
    cfg = iox.config.default()
    # global_cfg is a view: assigning its attributes changes cfg.
    cfg.global_cfg.root_path = iox.Path.new(root)
    cfg.global_cfg.prefix = iox.FileName.new(prefix)
    return cfg


def create_node(name: str, cfg=None) -> "iox.Node":
    """An iceoryx2 node with touchplan's configuration and iceoryx2's signal handling off."""
    return (
        iox.NodeBuilder.new()
        .name(iox.NodeName.new(name))
        .config(cfg if cfg is not None else config())
        .signal_handling_mode(iox.SignalHandlingMode.Disabled)
        .create(iox.ServiceType.Ipc)
    )


@dataclass(frozen=True)
class Topic:
    """A publish-subscribe service of the contract (``topics::*`` in ipc/src/services.rs)."""

    suffix: str
    payload: type
    max_publishers: int
    history: int
    subscriber_max_buffer: int
    max_subscribers: int = 16
    max_nodes: int = 32

    def name(self, ns: str) -> str:
        return f"{ns}/{self.suffix}"

    def open(self, node, ns: str):
        """Opens or creates the service with exactly this QoS (safe overflow on) and checks it."""
        full = self.name(ns)
        factory = (
            node.service_builder(iox.ServiceName.new(full))
            .publish_subscribe(self.payload)
            .max_publishers(self.max_publishers)
            .max_subscribers(self.max_subscribers)
            .history_size(self.history)
            .subscriber_max_buffer_size(self.subscriber_max_buffer)
            .max_nodes(self.max_nodes)
            .enable_safe_overflow(True)
            .open_or_create()
        )
        sc = factory.static_config
        found = (
            sc.max_publishers,
            sc.max_subscribers,
            sc.history_size,
            sc.subscriber_max_buffer_size,
            sc.max_nodes,
            sc.has_safe_overflow,
        )
        expected = (
            self.max_publishers,
            self.max_subscribers,
            self.history,
            self.subscriber_max_buffer,
            self.max_nodes,
            True,
        )
        if found != expected:
            raise ContractError(
                f"service {full} exists with (max_publishers, max_subscribers, history, "
                f"buffer, max_nodes, safe_overflow) = {found}, expected {expected}"
            )
        return factory

    def publisher(self, node, ns: str):
        return self.open(node, ns).publisher_builder().create()

    def subscriber(self, node, ns: str, buffer: int = 1):
        size = max(1, min(buffer, self.subscriber_max_buffer))
        return self.open(node, ns).subscriber_builder().buffer_size(size).create()


@dataclass(frozen=True)
class EventTopic:
    """An event service of the contract."""

    suffix: str
    max_notifiers: int
    max_listeners: int
    max_nodes: int = 32

    def name(self, ns: str) -> str:
        return f"{ns}/{self.suffix}"

    def open(self, node, ns: str):
        full = self.name(ns)
        factory = (
            node.service_builder(iox.ServiceName.new(full))
            .event()
            .max_notifiers(self.max_notifiers)
            .max_listeners(self.max_listeners)
            .max_nodes(self.max_nodes)
            .open_or_create()
        )
        sc = factory.static_config
        if (sc.max_notifiers, sc.max_listeners) != (self.max_notifiers, self.max_listeners):
            raise ContractError(
                f"service {full} exists with max_notifiers={sc.max_notifiers} "
                f"max_listeners={sc.max_listeners}, expected {self.max_notifiers}/{self.max_listeners}"
            )
        return factory

    def listener(self, node, ns: str):
        return self.open(node, ns).listener_builder().create()

    def notifier(self, node, ns: str):
        return self.open(node, ns).notifier_builder().create()


# The services (ipc/src/services.rs, `topics`): suffix, payload, max publishers, history, buffer.
JOINT_STATE = Topic("ethercat/joint_state", tt.JointState, 1, 1, 16)
CYCLE = EventTopic("ethercat/cycle", max_notifiers=1, max_listeners=16)
PROCESS_DATA_OUT = Topic("bus/process_data_out", tt.ProcessDataOut, 1, 0, 2)
PROCESS_DATA_OUT_EVENT = EventTopic("bus/process_data_out/event", 1, 4)
PROCESS_DATA_IN = Topic("bus/process_data_in", tt.ProcessDataIn, 1, 0, 2)
PROCESS_DATA_IN_EVENT = EventTopic("bus/process_data_in/event", 1, 4)
CAN_BUS = Topic("bus/can", tt.CanFrame, 4, 0, 64)
CAN_BUS_EVENT = EventTopic("bus/can/event", 4, 8)
TACTILE = Topic("tactile/sample", tt.TactileSample, 1, 1, 16)
CONTACT_FORCE = Topic("filter/contact_force", tt.ContactForce, 1, 1, 16)
CONTACT_FORCE_EVENT = EventTopic("filter/contact_force/event", 1, 8)
JOINT_COMMAND = Topic("planner/joint_command", tt.JointCommand, 1, 1, 16)
PLANNER_STATUS = Topic("planner/status", tt.PlannerStatus, 1, 1, 16)
TASK_GOAL = Topic("planner/goal", tt.TaskGoal, 4, 1, 8)
HEARTBEAT = Topic("health/heartbeat", tt.Heartbeat, 16, 0, 256)
POWER_COMMAND = Topic("power/command", tt.PowerCommand, 1, 1, 16)
RELAY_STATE = Topic("power/relay", tt.RelayState, 1, 1, 16)
SIM_CONTROL = Topic("sim/control", tt.SimControl, 8, 0, 32)


def monotonic_ns() -> int:
    """CLOCK_MONOTONIC in ns (the clock of every header time)."""
    import time

    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


class StampingPublisher:
    """A publisher that stamps ``header.seq`` (+1 per sample, from 0) and
    ``header.t_produced_ns`` like the Rust ``Publisher::send``; ``cycle`` and ``t_cycle_ns``
    are the caller's."""

    def __init__(self, inner):
        self.inner = inner
        self.seq = 0

    def send(self, value) -> None:
        value.header.seq = self.seq
        value.header.t_produced_ns = monotonic_ns()
        self.inner.send_copy(value)
        self.seq += 1

    def delete(self) -> None:
        self.inner.delete()


def latest(subscriber, payload: type):
    """Drains the subscriber and returns a copy of the newest sample (None if there was none)."""
    newest = None
    while True:
        sample = subscriber.receive()
        if sample is None:
            return newest
        newest = payload.from_buffer_copy(sample.payload().contents)
        sample.delete()
