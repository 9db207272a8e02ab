#!/usr/bin/env python3
"""A Zenoh peer on another host (a network namespace in the tests): what a lab's remote
screen, logger or ROS 2 node sees of the touchplan bridge, with libraries that are not ours:
`eclipse-zenoh` (PyPI) for the session and `rosbags` (PyPI) to decode and encode the ROS 2
CDR messages and to compute the ROS 2 type hashes (REP 2011).

    remote_peer.py --connect tcp/ADDR:PORT --ns NAMESPACE --duration S [--goal-json JSON]
                   [--goal-point X,Y,Z] [--frame base_link] [--out FILE]

It subscribes to the plain JSON keys of the joint state and the contact force, to the rmw_zenoh
keys of /joint_states (sensor_msgs/msg/JointState) and /touchplan/contact_wrench
(geometry_msgs/msg/WrenchStamped), reads the bridge's ROS 2 graph from its liveliness tokens,
optionally sends a TaskGoal as JSON and a goal as a PointStamped (on the key built from the
bridge's subscription token, as a ROS 2 node would), collects the acknowledgements, and prints
one JSON object with what it received: counts, rates, latency (CLOCK_MONOTONIC, shared by the
namespaces of one machine), and the checks of the CDR messages against the JSON ones.
With --duration 0 it runs until SIGTERM (the measurement tool's sink).
"""

import argparse
import json
import signal
import struct
import sys
import threading
import time

import zenoh
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS2_JAZZY)
MONO = time.CLOCK_MONOTONIC


def now_ns():
    return time.clock_gettime_ns(MONO)


def percentile(values, q):
    if not values:
        return None
    s = sorted(values)
    i = min(len(s) - 1, max(0, int(round(q / 100.0 * (len(s) - 1)))))
    return s[i]


def rate(stamps):
    """Samples per second from producer stamps (ns)."""
    if len(stamps) < 2 or stamps[-1] <= stamps[0]:
        return None
    return (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1e9)


class Peer:
    def __init__(self, args):
        self.args = args
        self.lock = threading.Lock()
        self.js_json = []  # (recv_ns, t_produced_ns, seq, positions)
        self.cf_json = []  # (recv_ns, t_produced_ns, force_sen of contact 0)
        self.js_cdr = []  # (recv_ns, key, names, positions, velocities, stamp_ns, attachment)
        self.cf_cdr = []  # (recv_ns, key, force, torque, frame)
        self.acks = []
        self.errors = []
        self.stop = threading.Event()

    def on_js_json(self, sample):
        t = now_ns()
        try:
            v = json.loads(bytes(sample.payload.to_bytes()))
            with self.lock:
                self.js_json.append(
                    (t, v["header"]["t_produced_ns"], v["header"]["seq"], v["position"])
                )
        except Exception as e:  # noqa: BLE001 - report, do not die in a callback
            self.errors.append(f"joint_state json: {e}")

    def on_cf_json(self, sample):
        t = now_ns()
        try:
            v = json.loads(bytes(sample.payload.to_bytes()))
            f = v["contacts"][0]["force_sen"] if v["contacts"] else [0.0, 0.0, 0.0]
            with self.lock:
                self.cf_json.append((t, v["header"]["t_produced_ns"], f))
        except Exception as e:  # noqa: BLE001
            self.errors.append(f"contact_force json: {e}")

    def on_js_cdr(self, sample):
        t = now_ns()
        try:
            m = TS.deserialize_cdr(bytes(sample.payload.to_bytes()), "sensor_msgs/msg/JointState")
            att = sample.attachment.to_bytes() if sample.attachment is not None else b""
            stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            with self.lock:
                self.js_cdr.append(
                    (
                        t,
                        str(sample.key_expr),
                        list(m.name),
                        [float(x) for x in m.position],
                        [float(x) for x in m.velocity],
                        stamp,
                        bytes(att),
                        m.header.frame_id,
                        len(m.effort),
                    )
                )
        except Exception as e:  # noqa: BLE001
            self.errors.append(f"JointState cdr: {e}")

    def on_cf_cdr(self, sample):
        t = now_ns()
        try:
            m = TS.deserialize_cdr(
                bytes(sample.payload.to_bytes()), "geometry_msgs/msg/WrenchStamped"
            )
            f = [m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]
            tq = [m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z]
            with self.lock:
                self.cf_cdr.append((t, str(sample.key_expr), f, tq, m.header.frame_id))
        except Exception as e:  # noqa: BLE001
            self.errors.append(f"WrenchStamped cdr: {e}")

    def on_ack(self, sample):
        try:
            v = json.loads(bytes(sample.payload.to_bytes()))
            v["key"] = str(sample.key_expr)
            v["recv_ns"] = now_ns()
            with self.lock:
                self.acks.append(v)
        except Exception as e:  # noqa: BLE001
            self.errors.append(f"ack: {e}")


def point_goal(frame, xyz, stamp_ns):
    Time = TS.types["builtin_interfaces/msg/Time"]
    Header = TS.types["std_msgs/msg/Header"]
    Point = TS.types["geometry_msgs/msg/Point"]
    PointStamped = TS.types["geometry_msgs/msg/PointStamped"]
    msg = PointStamped(
        header=Header(
            stamp=Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000),
            frame_id=frame,
        ),
        point=Point(x=xyz[0], y=xyz[1], z=xyz[2]),
    )
    return bytes(TS.serialize_cdr(msg, "geometry_msgs/msg/PointStamped"))


def wait_acks(peer, goal_id, want, timeout):
    end = time.time() + timeout
    while time.time() < end:
        with peer.lock:
            got = [a["status"] for a in peer.acks if a.get("goal_id") == goal_id]
        if any(s in want for s in got):
            return got
        time.sleep(0.05)
    with peer.lock:
        return [a["status"] for a in peer.acks if a.get("goal_id") == goal_id]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--ns", required=True)
    ap.add_argument("--domain", type=int, default=0)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--goal-json")
    ap.add_argument("--goal-point")
    ap.add_argument("--frame", default="base_link")
    ap.add_argument("--out")
    args = ap.parse_args()

    peer = Peer(args)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    pre = f"touchplan/{args.ns}"
    d = args.domain
    subs = [
        session.declare_subscriber(f"{pre}/ethercat/joint_state", peer.on_js_json),
        session.declare_subscriber(f"{pre}/filter/contact_force", peer.on_cf_json),
        session.declare_subscriber(f"{d}/joint_states/**", peer.on_js_cdr),
        session.declare_subscriber(f"{d}/touchplan/contact_wrench/**", peer.on_cf_cdr),
        session.declare_subscriber(f"{pre}/planner/goal_ack/*", peer.on_ack),
    ]
    signal.signal(signal.SIGTERM, lambda *_: peer.stop.set())
    signal.signal(signal.SIGINT, lambda *_: peer.stop.set())
    t_start = now_ns()
    time.sleep(1.0)

    # The bridge's ROS 2 graph, as a ROS 2 node's discovery reads it.
    tokens = []
    for reply in session.liveliness().get(f"@ros2_lv/{d}/**", timeout=3.0):
        if reply.ok is not None:
            tokens.append(str(reply.ok.key_expr))

    goals = {}
    if args.goal_json:
        g = json.loads(args.goal_json)
        session.put(f"{pre}/planner/goal", json.dumps(g))
        goals["json"] = {
            "goal_id": g["goal_id"],
            "acks": wait_acks(peer, g["goal_id"], ("done", "refused", "rejected", "timeout"), 30),
        }
    if args.goal_point:
        xyz = [float(v) for v in args.goal_point.split(",")]
        sub_tokens = [t for t in tokens if "/MS/" in t and "PointStamped_" in t]
        if not sub_tokens:
            goals["ros2"] = {"error": "no PointStamped subscription token", "tokens": tokens}
        else:
            parts = sub_tokens[0].split("/")
            # @ros2_lv/<d>/<zid>/<nid>/<id>/MS/<enclave>/<ns>/<node>/<topic>/<type>/<hash>/<qos>
            topic, dds, rihs = parts[9].replace("%", "/"), parts[10], parts[11]
            key = f"{d}/{topic.strip('/')}/{dds}/{rihs}"
            stamp = time.time_ns()
            session.put(key, point_goal(args.frame, xyz, stamp))
            goals["ros2"] = {
                "key": key,
                "goal_id": stamp,
                "acks": wait_acks(peer, stamp, ("done", "refused", "rejected", "timeout"), 30),
            }
        # A point in another frame is refused by the bridge, with its reason.
        bad_stamp = time.time_ns()
        if sub_tokens:
            session.put(key, point_goal("map", xyz, bad_stamp))
            goals["ros2_bad_frame"] = {
                "goal_id": bad_stamp,
                "acks": wait_acks(peer, bad_stamp, ("rejected",), 5),
            }

    if args.duration > 0:
        end = t_start + int(args.duration * 1e9)
        while now_ns() < end and not peer.stop.is_set():
            time.sleep(0.05)
    else:
        while not peer.stop.is_set():
            time.sleep(0.05)
    t_end = now_ns()
    for s in subs:
        s.undeclare()

    with peer.lock:
        js_json, cf_json = list(peer.js_json), list(peer.cf_json)
        js_cdr, cf_cdr = list(peer.js_cdr), list(peer.cf_cdr)
        acks = list(peer.acks)
    lat = [(r - p) / 1000.0 for (r, p, _, _) in js_json]
    by_pos = {tuple(p): (tp, seq) for (_, tp, seq, p) in js_json}
    matched = sum(1 for row in js_cdr if tuple(row[3]) in by_pos)
    # The CDR stamp is the wall-clock form of the same t_produced_ns: offset within 1 ms.
    wall_minus_mono = time.time_ns() - now_ns()
    stamp_err = [
        abs(row[5] - (by_pos[tuple(row[3])][0] + wall_minus_mono)) / 1e6
        for row in js_cdr
        if tuple(row[3]) in by_pos
    ]
    cf_by_force = {tuple(f) for (_, _, f) in cf_json}
    cf_matched = sum(1 for row in cf_cdr if tuple(row[2]) in cf_by_force)
    att_ok = sum(
        1
        for row in js_cdr
        if len(row[6]) == 33 and row[6][16] == 16
    )
    att_seq = [struct.unpack("<q", row[6][:8])[0] for row in js_cdr if len(row[6]) == 33]
    gaps = sum(1 for a, b in zip(js_json, js_json[1:]) if b[2] < a[2])
    out = {
        "duration_s": (t_end - t_start) / 1e9,
        "tokens": tokens,
        "hashes": {
            t: TS.hash_rihs01(t)
            for t in (
                "sensor_msgs/msg/JointState",
                "geometry_msgs/msg/WrenchStamped",
                "geometry_msgs/msg/PointStamped",
            )
        },
        "joint_state_json": {
            "count": len(js_json),
            "rate_hz": rate([tp for (_, tp, _, _) in js_json]),
            "latency_us": {
                "p50": percentile(lat, 50),
                "p99": percentile(lat, 99),
                "max": max(lat) if lat else None,
            },
            "out_of_order": gaps,
            "joints": len(js_json[0][3]) if js_json else 0,
        },
        "contact_force_json": {
            "count": len(cf_json),
            "rate_hz": rate([tp for (_, tp, _) in cf_json]),
        },
        "joint_state_cdr": {
            "count": len(js_cdr),
            "keys": sorted({row[1] for row in js_cdr}),
            "names": js_cdr[-1][2] if js_cdr else [],
            "frame_id": js_cdr[-1][7] if js_cdr else None,
            "effort_len": js_cdr[-1][8] if js_cdr else None,
            "matched_json": matched,
            "stamp_error_ms_max": max(stamp_err) if stamp_err else None,
            "attachments_ok": att_ok,
            "attachment_seq_increasing": all(b > a for a, b in zip(att_seq, att_seq[1:])),
            "rate_hz": rate([row[5] for row in js_cdr]),
        },
        "contact_force_cdr": {
            "count": len(cf_cdr),
            "keys": sorted({row[1] for row in cf_cdr}),
            "matched_json": cf_matched,
            "torque_zero": all(row[3] == [0.0, 0.0, 0.0] for row in cf_cdr),
            "frame_id": cf_cdr[-1][4] if cf_cdr else None,
            "rate_hz": rate([row[0] for row in cf_cdr]),
        },
        "goals": goals,
        "acks": acks,
        "errors": peer.errors[:20],
    }
    text = json.dumps(out)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)
    print(text)
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
