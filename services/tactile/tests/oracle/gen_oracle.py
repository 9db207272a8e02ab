#!/usr/bin/env python3
"""Independent oracle for touchplan-tactile (numpy + scipy), written straight from the paper.

Reads config/tactile/link4.toml and writes tests/data/oracle_link4.json with:
  - the singular values / condition number of the 6x8 map,
  - `inverse`: loads (force at a point, couples) in given orientations -> the minimum-norm
    sensor compressions (numpy lstsq) on top of the preload,
  - `forward`: random sensor compressions + orientations -> F_res, tau_res (eqs. 1, 2),
    F_sen, tau_p (eqs. 3, 4 with the cover weight) and r_hat by the literal eq. (5).

Conventions (see src/module.rs): the sensor's force on the cover is F_S,i = -s_i n_i.
Run: python3 services/tactile/tests/oracle/gen_oracle.py   (from the repository root)
"""
import json
import pathlib
import tomllib

import numpy as np
from scipy.spatial.transform import Rotation

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parents[3]
cfg = tomllib.loads((ROOT / "config/tactile/link4.toml").read_text())

r = np.array([s["position"] for s in cfg["sensors"]], dtype=float)
n = np.array([s["axis"] for s in cfg["sensors"]], dtype=float)
n /= np.linalg.norm(n, axis=1, keepdims=True)
p = np.array([s["preload_n"] for s in cfg["sensors"]], dtype=float)
mass = cfg["cover"]["mass_kg"]
com = np.array(cfg["cover"]["com"], dtype=float)
g = np.array(cfg.get("gravity", [0, 0, -9.81]), dtype=float)

A = np.vstack([n.T, np.cross(r, n).T])
sv = np.linalg.svd(A, compute_uv=False)
As = A.copy()
As[3:] /= 0.1
svs = np.linalg.svd(As, compute_uv=False)

rng = np.random.default_rng(20260101)


def weight_in_module(quat_xyzw):
    # Rotation maps module -> world; the weight m g in the module frame is R^T m g.
    R = Rotation.from_quat(quat_xyzw).as_matrix()
    return R.T @ (mass * g)


inverse = []
for k in range(24):
    q = Rotation.random(random_state=rng.integers(1 << 31)).as_quat()
    f = rng.normal(size=3) * 2.0
    pt = rng.uniform([-0.1, -0.05, -0.05], [0.1, 0.05, 0.05])
    couple = rng.normal(size=3) * 0.05 if k % 4 == 3 else np.zeros(3)
    fg = weight_in_module(q)
    w = np.concatenate([f + fg, np.cross(pt, f) + couple + np.cross(com, fg)])
    s, *_ = np.linalg.lstsq(A, w, rcond=None)  # minimum-norm solution
    inverse.append(
        dict(quat_xyzw=q.tolist(), force=f.tolist(), point=pt.tolist(), couple=couple.tolist(),
             sensor_forces=(p + s).tolist())
    )

forward = []
for k in range(24):
    q = Rotation.random(random_state=rng.integers(1 << 31)).as_quat()
    s = rng.uniform(2.0, 18.0, size=8)
    fs = -s[:, None] * n                      # F_S,i on the cover
    f_res = fs.sum(axis=0)                    # eq. (1)
    tau_res = np.cross(r, fs).sum(axis=0)     # eq. (2)
    fg = weight_in_module(q)
    f_sen = -fg - f_res                       # eq. (3)
    tau_p = -tau_res - np.cross(com, fg)      # eq. (4) (+ weight torque; zero for com = O)
    c = np.cross(f_sen, tau_p)
    r_hat = c / np.linalg.norm(c) * np.linalg.norm(tau_p) / np.linalg.norm(f_sen)  # eq. (5)
    forward.append(
        dict(quat_xyzw=q.tolist(), sensor_forces=s.tolist(), f_res=f_res.tolist(),
             tau_res=tau_res.tolist(), force=f_sen.tolist(), torque=tau_p.tolist(),
             r_hat_eq5=r_hat.tolist(),
             # The wrench axis' point closest to O (equals eq. (5) when tau_p is perpendicular
             # to F_sen; random sensor forces give a tau_p with a component along F_sen).
             r_hat_closest=(c / np.dot(f_sen, f_sen)).tolist())
    )

out = dict(
    singular_values=sv.tolist(),
    condition_number=float(sv[0] / sv[-1]),
    scaled_condition_number_0p1m=float(svs[0] / svs[-1]),
    inverse=inverse,
    forward=forward,
)
dst = HERE.parent / "data/oracle_link4.json"
dst.write_text(json.dumps(out, indent=1) + "\n")
print(f"wrote {dst.relative_to(ROOT)}: cond {out['condition_number']:.3f}, "
      f"scaled {out['scaled_condition_number_0p1m']:.3f}")
