#!/usr/bin/env python3
"""A remote Zenoh peer of touchplan's bridge, for tests/tests/bridge_veth.rs.

Runs in another network namespace than the pipeline (`ip netns exec`), connects to the bridge's
endpoint and reads, with implementations that are not touchplan's:

- the JSON samples on `touchplan/<namespace>/**` (Python's json), per key: count, and for the
  joint states the latency from the producer's stamp (`header.t_produced_ns`, CLOCK_MONOTONIC)
  to the receipt here (CLOCK_MONOTONIC is one clock for every namespace of the machine);
- the ROS 2 CDR messages on rmw_zenoh's keys (`<domain>/<topic>/<dds type>/<type hash>`),
  decoded with rosbags (PyPI `rosbags`, its own CDR deserializer and ROS 2 message definitions):
  sensor_msgs/msg/JointState, geometry_msgs/msg/WrenchStamped, geometry_msgs/msg/PointStamped.

Protocol on stdin/stdout (one line each): prints `READY` once every expected key has data;
then reads commands: `reset` (clears the counts and latencies, prints `OK`), `goal X Y Z`
(finds the bridge's goal subscription through rmw_zenoh's liveliness tokens, as a ROS 2 node
would, sends a geometry_msgs/msg/PointStamped serialized by rosbags on its key, waits for the
acknowledgements `accepted` then `done` on `.../planner/goal_ack/<id>`, prints `GOAL <json>`),
`report` (prints `REPORT <json>`: counts, rates, latency percentiles, decoded examples, decode
errors), `quit`.

    zenoh_peer.py --connect tcp/10.77.1.1:7448 --prefix touchplan/<ns> [--domain 0]
                  [--rcvbuf BYTES] [--expect KEY]...
"""
import argparse, json, sys, threading, time

import zenoh
from rosbags.typesys import Stores, get_typestore

TYPES = {
    "sensor_msgs::msg::dds_::JointState_": "sensor_msgs/msg/JointState",
    "geometry_msgs::msg::dds_::WrenchStamped_": "geometry_msgs/msg/WrenchStamped",
    "geometry_msgs::msg::dds_::PointStamped_": "geometry_msgs/msg/PointStamped",
}


def percentile(sorted_values, q):
    if not sorted_values:
        return None
    i = round((len(sorted_values) - 1) * q)
    return sorted_values[i]


class Peer:
    def __init__(self, args):
        self.args = args
        self.store = get_typestore(Stores.ROS2_JAZZY)
        self.lock = threading.Lock()
        self.reset()
        self.acks = []
        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
        conf.insert_json5("listen/endpoints", "[]")
        conf.insert_json5("scouting/multicast/enabled", "false")
        if args.rcvbuf:
            conf.insert_json5("transport/link/tcp/so_rcvbuf", str(args.rcvbuf))
        self.session = zenoh.open(conf)
        self.subs = [
            self.session.declare_subscriber(f"{args.prefix}/**", self.on_json),
            self.session.declare_subscriber(f"{args.domain}/**", self.on_cdr),
        ]

    def reset(self):
        with self.lock:
            self.t0 = time.monotonic()
            self.json_counts = {}
            self.cdr_counts = {}
            self.latency_ns = []
            self.examples = {}
            self.errors = []

    def on_json(self, sample):
        now = time.monotonic_ns()
        key = str(sample.key_expr)
        try:
            value = json.loads(bytes(sample.payload.to_bytes()))
        except Exception as e:  # counted, never fatal
            with self.lock:
                self.errors.append(f"{key}: not JSON: {e}")
            return
        with self.lock:
            if "/planner/goal_ack/" in key:
                self.acks.append(value)
                return
            self.json_counts[key] = self.json_counts.get(key, 0) + 1
            if key.endswith("/ethercat/joint_state"):
                t = value.get("header", {}).get("t_produced_ns")
                if isinstance(t, int) and t > 0:
                    self.latency_ns.append(now - t)
                self.examples.setdefault("json_joint_state", value)

    def on_cdr(self, sample):
        key = str(sample.key_expr)
        parts = key.split("/")
        dds = next((p for p in parts if p in TYPES), None)
        if dds is None:
            return
        typename = TYPES[dds]
        try:
            msg = self.store.deserialize_cdr(bytes(sample.payload.to_bytes()), typename)
        except Exception as e:
            with self.lock:
                self.errors.append(f"{key}: rosbags cannot decode {typename}: {e}")
            return
        with self.lock:
            self.cdr_counts[key] = self.cdr_counts.get(key, 0) + 1
            if typename not in self.examples:
                self.examples[typename] = describe(msg, typename)

    def ros_goal_key(self):
        """The bridge's PointStamped subscription, from its liveliness token (rmw_zenoh)."""
        for reply in self.session.liveliness().get(f"@ros2_lv/{self.args.domain}/**", timeout=3.0):
            try:
                token = str(reply.ok.key_expr)
            except Exception:
                continue
            f = token.split("/")
            if "MS" not in f:
                continue
            i = f.index("MS")
            # .../MS/<enclave>/<namespace>/<node>/<topic>/<dds type>/<type hash>/<qos>
            topic, dds, hash_ = f[i + 4], f[i + 5], f[i + 6]
            if dds == "geometry_msgs::msg::dds_::PointStamped_":
                topic = topic.replace("%", "/").strip("/")
                return f"{self.args.domain}/{topic}/{dds}/{hash_}", token
        return None, None

    def goal(self, x, y, z):
        key, token = self.ros_goal_key()
        if key is None:
            return {"error": "no PointStamped subscription in the liveliness tokens"}
        Header = self.store.types["std_msgs/msg/Header"]
        Time = self.store.types["builtin_interfaces/msg/Time"]
        Point = self.store.types["geometry_msgs/msg/Point"]
        PointStamped = self.store.types["geometry_msgs/msg/PointStamped"]
        now = time.time_ns()
        stamp = Time(sec=now // 1_000_000_000, nanosec=now % 1_000_000_000)
        msg = PointStamped(header=Header(stamp=stamp, frame_id="base_link"), point=Point(x=x, y=y, z=z))
        goal_id = now  # the bridge takes the stamp (ns) as the goal id
        payload = bytes(self.store.serialize_cdr(msg, "geometry_msgs/msg/PointStamped"))
        t_sent = time.monotonic()
        # A command, not a sample: blocking congestion control and a high priority (Zenoh's
        # default for a put drops it when the link is congested, as it may be right after this
        # peer was stopped), sent again while not even the bridge's `relayed` came back.
        put = lambda: self.session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK,
                                       priority=zenoh.Priority.INTERACTIVE_HIGH)
        put()
        attempts, last_put = 1, time.monotonic()
        got = {}
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and "done" not in got:
            if not got and time.monotonic() - last_put > 2.0 and attempts < 5:
                put()
                attempts, last_put = attempts + 1, time.monotonic()
            with self.lock:
                for a in self.acks:
                    if a.get("goal_id") == goal_id:
                        got.setdefault(a.get("status"), round(time.monotonic() - t_sent, 3))
                    if a.get("goal_id") == goal_id and a.get("status") == "rejected":
                        got["rejected_reason"] = a.get("reason")
            if "rejected" in got:
                break
            time.sleep(0.01)
        return {"key": key, "token": token, "goal_id": goal_id, "acks_s": got, "attempts": attempts}

    def report(self):
        with self.lock:
            secs = time.monotonic() - self.t0
            lat = sorted(self.latency_ns)
            return {
                "seconds": secs,
                "json": {k: {"count": n, "hz": n / secs} for k, n in self.json_counts.items()},
                "cdr": {k: {"count": n, "hz": n / secs} for k, n in self.cdr_counts.items()},
                "latency_us": {
                    "n": len(lat),
                    "p50": percentile(lat, 0.5) / 1e3 if lat else None,
                    "p99": percentile(lat, 0.99) / 1e3 if lat else None,
                    "max": lat[-1] / 1e3 if lat else None,
                },
                "examples": self.examples,
                "errors": self.errors[:20],
            }


def describe(msg, typename):
    h = msg.header
    out = {"stamp_ns": int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec), "frame_id": h.frame_id}
    if typename == "sensor_msgs/msg/JointState":
        out.update(name=list(msg.name), position=[float(v) for v in msg.position],
                   velocity=[float(v) for v in msg.velocity], effort=[float(v) for v in msg.effort])
    elif typename == "geometry_msgs/msg/WrenchStamped":
        f, t = msg.wrench.force, msg.wrench.torque
        out.update(force=[f.x, f.y, f.z], torque=[t.x, t.y, t.z])
    elif typename == "geometry_msgs/msg/PointStamped":
        out.update(point=[msg.point.x, msg.point.y, msg.point.z])
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--connect", required=True)
    ap.add_argument("--prefix", required=True)
    ap.add_argument("--domain", type=int, default=0)
    ap.add_argument("--rcvbuf", type=int, default=0, help="TCP receive buffer (bytes; 0: the system's)")
    ap.add_argument("--expect", action="append", default=[],
                    help="a key (JSON, under --prefix; or a CDR type name) that must have data before READY")
    a = ap.parse_args()
    peer = Peer(a)
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        with peer.lock:
            have = list(peer.json_counts) + list(peer.cdr_counts)
        if all(any(e in k for k in have) for e in a.expect):
            break
        time.sleep(0.05)
    else:
        print("TIMEOUT " + json.dumps(peer.report()), flush=True)
        return 1
    print("READY", flush=True)
    for line in sys.stdin:
        cmd = line.split()
        if not cmd:
            continue
        if cmd[0] == "reset":
            peer.reset()
            print("OK", flush=True)
        elif cmd[0] == "goal":
            print("GOAL " + json.dumps(peer.goal(*map(float, cmd[1:4]))), flush=True)
        elif cmd[0] == "report":
            print("REPORT " + json.dumps(peer.report()), flush=True)
        elif cmd[0] == "quit":
            break
    peer.session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
