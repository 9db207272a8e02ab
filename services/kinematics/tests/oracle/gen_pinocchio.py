#!/usr/bin/env python3
"""Reference vectors for touchplan-kinematics from pinocchio (an independent implementation).

Writes one JSON file per chain next to this script:
  crops9.json  -- config/robot/crops9.urdf, base_link -> tool0
  arm7.json    -- tests/oracle/arm7.urdf,   world -> ee_link

For random joint vectors within the limits it stores the world pose of every frame on the
path and, for points fixed on several links, the world position and the 3xN position Jacobian
d p_world / d q in the WORLD frame (pinocchio's LOCAL_WORLD_ALIGNED linear part), with columns
in the chain's actuated-joint order. The Rust test tests/pinocchio_oracle.rs compares to ~1e-12.

Usage: pip install pin numpy && python3 gen_pinocchio.py   (CI has no Python: commit the JSON)
"""

import json
import os

import numpy as np
import pinocchio as pin

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", "..", "..", ".."))

CHAINS = [
    {
        "name": "crops9",
        "urdf": os.path.join(ROOT, "config", "robot", "crops9.urdf"),
        "urdf_rel": "config/robot/crops9.urdf",
        "base": "base_link",
        "tip": "tool0",
        # joints on the base..tip path, in chain order
        "joints": [f"joint{i}" for i in range(1, 10)],
        "frames": ["base_link"] + [f"link{i}" for i in range(1, 10)] + ["tactile_link4", "tool0"],
        "points": [
            ("link2", [0.03, -0.02, 0.05]),
            ("link4", [0.175, 0.06, 0.0]),
            ("tactile_link4", [0.0, 0.0, 0.0]),
            ("tactile_link4", [0.05, -0.06, 0.02]),
            ("link7", [0.02, 0.01, -0.03]),
            ("tool0", [0.0, 0.0, 0.0]),
            ("tool0", [0.01, 0.02, 0.03]),
        ],
    },
    {
        "name": "arm7",
        "urdf": os.path.join(HERE, "arm7.urdf"),
        "urdf_rel": "services/kinematics/tests/oracle/arm7.urdf",
        "base": "world",
        "tip": "ee_link",
        "joints": [f"j{i}" for i in range(1, 8)],
        "frames": ["world", "base_link", "link1", "link2", "link3", "link3b", "link4",
                   "link5", "sensor5", "link6", "link7", "ee_link"],
        "points": [
            ("link1", [0.1, 0.0, 0.0]),
            ("link3b", [0.02, -0.04, 0.06]),
            ("link4", [0.0, 0.0, 0.0]),
            ("sensor5", [0.03, 0.02, -0.01]),
            ("link6", [-0.05, 0.1, 0.02]),
            ("ee_link", [0.0, 0.0, 0.0]),
            ("ee_link", [0.02, -0.01, 0.04]),
        ],
    },
]

SAMPLES = 20


def joint_ids(model, names):
    ids = []
    for n in names:
        if not model.existJointName(n):
            raise SystemExit(f"joint {n} not in pinocchio model")
        ids.append(model.getJointId(n))
    return ids


def random_q(model, ids, rng, urdf_limits):
    """Chain q (actuated order) and the full pinocchio configuration."""
    q_chain = []
    q_pin = pin.neutral(model)
    for jid, (lo, hi) in zip(ids, urdf_limits):
        if not (np.isfinite(lo) and np.isfinite(hi)):
            lo, hi = -np.pi, np.pi
        v = float(rng.uniform(lo, hi))
        q_chain.append(v)
        jm = model.joints[jid]
        if jm.nq == 2:  # continuous joint: (cos, sin)
            q_pin[jm.idx_q] = np.cos(v)
            q_pin[jm.idx_q + 1] = np.sin(v)
        else:
            q_pin[jm.idx_q] = v
    return q_chain, q_pin


def urdf_limits(model, ids):
    lims = []
    for jid in ids:
        jm = model.joints[jid]
        if jm.nq == 2:
            lims.append((-np.inf, np.inf))
        else:
            lims.append((float(model.lowerPositionLimit[jm.idx_q]),
                         float(model.upperPositionLimit[jm.idx_q])))
    return lims


def main():
    rng = np.random.default_rng(20261213)
    for spec in CHAINS:
        model = pin.buildModelFromUrdf(spec["urdf"])
        ids = joint_ids(model, spec["joints"])
        lims = urdf_limits(model, ids)
        # one operational frame per test point: parent frame placement * translation(p)
        point_frames = []
        for k, (fname, p) in enumerate(spec["points"]):
            fid = model.getFrameId(fname)
            if fid >= len(model.frames):
                raise SystemExit(f"frame {fname} not in pinocchio model")
            parent = model.frames[fid]
            placement = parent.placement * pin.SE3(np.eye(3), np.array(p, dtype=float))
            pf = pin.Frame(f"pt{k}_{fname}", parent.parentJoint, fid, placement, pin.FrameType.OP_FRAME)
            point_frames.append(model.addFrame(pf))
        data = model.createData()
        samples = []
        for _ in range(SAMPLES):
            q_chain, q_pin = random_q(model, ids, rng, lims)
            pin.forwardKinematics(model, data, q_pin)
            pin.updateFramePlacements(model, data)
            pin.computeJointJacobians(model, data, q_pin)
            frames = {}
            for fname in spec["frames"]:
                oMf = data.oMf[model.getFrameId(fname)]
                frames[fname] = {
                    "position": oMf.translation.tolist(),
                    "rotation": oMf.rotation.tolist(),  # row-major 3x3
                }
            points = []
            for (fname, p), pfid in zip(spec["points"], point_frames):
                J = pin.getFrameJacobian(model, data, pfid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
                cols = [model.joints[jid].idx_v for jid in ids]
                Jp = J[:3, cols]
                points.append({
                    "link": fname,
                    "p_local": p,
                    "position": data.oMf[pfid].translation.tolist(),
                    "jacobian": Jp.tolist(),  # 3 rows x dof columns
                })
            samples.append({"q": q_chain, "frames": frames, "points": points})
        out = {
            "generator": "services/kinematics/tests/oracle/gen_pinocchio.py",
            "pinocchio_version": pin.__version__,
            "urdf": spec["urdf_rel"],
            "base": spec["base"],
            "tip": spec["tip"],
            "joints": spec["joints"],
            "samples": samples,
        }
        path = os.path.join(HERE, spec["name"] + ".json")
        with open(path, "w") as f:
            json.dump(out, f, indent=1)
            f.write("\n")
        print(f"wrote {path}: {SAMPLES} samples, nq={model.nq}, nv={model.nv}")


if __name__ == "__main__":
    main()
