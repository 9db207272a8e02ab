#!/usr/bin/env python3
"""An example planner stage in Python: move one joint by an offset and hold the others.

The Python twin of examples/joint-planner (Rust), swapped into the pipeline by
examples/python/launch.toml:

    [[stage]]
    name = "planner"
    command = "python3"
    args = ["examples/python/planner.py", "--joint", "2", "--offset", "0.2"]

What makes it a touchplan stage (see README.md beside this file):
  * a node in touchplan's private iceoryx2 root/prefix (env TOUCHPLAN_IOX2_ROOT/PREFIX) and
    services in the namespace from TOUCHPLAN_NAMESPACE, opened with the contract's QoS;
  * a heartbeat on health/heartbeat every 5 ms (stage "planner", its pid, state Ready, then
    Running once it commands, the cycle count);
  * per cycle (ethercat/cycle event): the newest JointState in, one JointCommand out with the
    joint state's header.cycle and header.t_cycle_ns;
  * SIGTERM (or SIGINT/SIGHUP): a last heartbeat (Stopping), ports and node dropped, exit 0.

Needs the iceoryx2 package, exactly the Rust side's version: pip install iceoryx2==0.10.0
"""

import argparse
import gc
import math
import os
import signal
import sys

sys.dont_write_bytecode = True  # no __pycache__ in the source tree
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import iceoryx2 as iox  # noqa: E402

import touchplan_iox as ti  # noqa: E402
import touchplan_types as tt  # noqa: E402

STAGE = "planner"


def parse_args(argv):
    p = argparse.ArgumentParser(
        description="Example planner stage in Python: move one joint by an offset and hold"
    )
    p.add_argument("--joint", type=int, default=2, help="the joint to move (0-based)")
    p.add_argument("--offset", type=float, default=0.2, help="how far to move it (rad or m)")
    p.add_argument("--gain", type=float, default=2.0, help="proportional gain (1/s)")
    p.add_argument("--max-speed", type=float, default=0.2, help="speed limit (rad/s or m/s)")
    a = p.parse_args(argv)
    if not 0 <= a.joint < tt.MAX_JOINTS:
        p.error(f"--joint must be in 0..{tt.MAX_JOINTS - 1}")
    if not (math.isfinite(a.offset) and a.gain > 0 and a.max_speed > 0):
        p.error("--offset must be finite, --gain and --max-speed > 0")
    return a


class Heartbeat:
    """The stage's heartbeat: sent every 5 ms and at once on a state change."""

    def __init__(self, publisher):
        self.pub = ti.StampingPublisher(publisher)
        self.beat = tt.Heartbeat()
        self.beat.set_text("stage", STAGE)
        self.beat.pid = os.getpid()
        self.beat.state = tt.StageState.STARTING
        self.next_ns = ti.monotonic_ns()

    def set_state(self, state):
        if state != self.beat.state:
            self.beat.state = state
            self.send()

    def send(self):
        self.pub.send(self.beat)

    def due(self, now_ns):
        """Sends the heartbeat if it is due; returns ns until the next one."""
        if now_ns >= self.next_ns:
            self.send()
            self.next_ns += ti.HEARTBEAT_PERIOD_NS
            if self.next_ns <= now_ns:  # fell behind (e.g. a pause): no burst of beats
                self.next_ns = now_ns + ti.HEARTBEAT_PERIOD_NS
        return self.next_ns - now_ns

    def end_cycle(self, started_ns, cycle):
        dt = ti.monotonic_ns() - started_ns
        b = self.beat
        b.cycles += 1
        b.header.cycle = cycle
        b.last_compute_ns = dt
        b.worst_compute_ns = max(b.worst_compute_ns, dt)


def run(args, stop):
    ns = ti.namespace_from_env()
    node = ti.create_node(STAGE)
    beat = Heartbeat(ti.HEARTBEAT.publisher(node, ns))
    beat.send()  # Starting
    joint_state = ti.JOINT_STATE.subscriber(node, ns, buffer=1)
    cycle = ti.CYCLE.listener(node, ns)
    commands = ti.StampingPublisher(ti.JOINT_COMMAND.publisher(node, ns))
    beat.set_state(tt.StageState.READY)
    print(
        f"python planner ready: namespace {ns}, joint {args.joint}, offset {args.offset}",
        file=sys.stderr,
        flush=True,
    )

    target = None
    cmd = tt.JointCommand()
    try:
        while not stop:
            wait_ns = beat.due(ti.monotonic_ns())
            try:
                woke = cycle.timed_wait(iox.Duration.from_nanos(max(wait_ns, 0)))
            except iox.ListenerWaitError:
                # Interrupted by a signal: the handler has run; the loop condition decides.
                continue
            if not woke:
                continue  # heartbeat time
            js = ti.latest(joint_state, tt.JointState)
            if js is None or js.flags & tt.JointState.INPUTS_STALE:
                continue
            started = ti.monotonic_ns()
            n = min(js.count, tt.MAX_JOINTS)
            if target is None:
                target = list(js.position)
                if args.joint < n:
                    target[args.joint] += args.offset
            cmd.count = n
            cmd.mode = tt.JointCommand.VELOCITY
            cmd.header.cycle = js.header.cycle
            cmd.header.t_cycle_ns = js.header.t_cycle_ns
            for i in range(n):
                v = args.gain * (target[i] - js.position[i])
                cmd.velocity[i] = min(max(v, -args.max_speed), args.max_speed)
                cmd.position[i] = js.position[i]
            commands.send(cmd)
            beat.end_cycle(started, js.header.cycle)
            beat.set_state(tt.StageState.RUNNING)
    finally:
        # A last heartbeat, then drop every port before the node: the node's files and the
        # services only it held are removed (iceoryx2 cleans up when the objects are freed).
        beat.set_state(tt.StageState.STOPPING)
        commands.delete()
        cycle.delete()
        joint_state.delete()
        beat.pub.delete()
        del commands, cycle, joint_state, beat, node
        gc.collect()
    print("python planner stopped", file=sys.stderr, flush=True)


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    stop = []

    def on_signal(signum, _frame):
        stop.append(signum)

    for s in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        signal.signal(s, on_signal)
    iox.set_log_level_from_env_or(iox.LogLevel.Warn)
    run(args, stop)
    return 0


if __name__ == "__main__":
    sys.exit(main())
