#!/usr/bin/env python3
"""Reference vectors for touchplan-planner, computed independently with numpy/scipy.

Writes rmrc_oracle.json next to this script. Run: python3 gen_oracle.py
(needs numpy and scipy; the Rust test only reads the committed JSON).

Cases: random 3x9 task Jacobian J_w, contact Jacobian J_p, diagonal weights W, unit contact
direction F_hat, desired task velocity w_dot. Reference quantities (undamped, far from
singular):
  pinv  = W^-1 J^T (J W^-1 J^T)^-1                         eq. (8), via numpy.linalg.solve
  N     = (I - pinv J) W^-1   (see rmrc.rs for the factor order)
  x_dot = F^T J_p pinv w_dot  (24),  k_n = F^T J_p N J_p^T F  (25)
  k_t   = F^T J_p pinv J_w J_p^T F  (26),  k_j = F^T J_p J_p^T F  (27)
  also numpy's SVD smallest singular value of J W^-1/2.
And the force of the closed loop (29)+(31) with only u_n, solved as an ODE by scipy's solve_ivp:
  F_dot = -(2d/T) F - F_int / T^2, F_int_dot = F, F(0) = F0, F_int(0) = 0.
"""

import json
import pathlib

import numpy as np
from scipy.integrate import solve_ivp

rng = np.random.default_rng(20240611)
DOF = 9
cases = []
for _ in range(12):
    jw = rng.uniform(-1, 1, (3, DOF))
    jp = rng.uniform(-1, 1, (3, DOF))
    w = rng.uniform(0.2, 5.0, DOF)
    f = rng.normal(size=3)
    f /= np.linalg.norm(f)
    wd = rng.uniform(-1, 1, 3)
    winv = np.diag(1.0 / w)
    a = jw @ winv @ jw.T
    pinv = winv @ jw.T @ np.linalg.solve(a, np.eye(3))
    n = (np.eye(DOF) - pinv @ jw) @ winv
    g = jp.T @ f
    sigma = np.linalg.svd(jw @ np.diag(1.0 / np.sqrt(w)), compute_uv=False).min()
    cases.append(
        {
            "j_w": jw.tolist(),
            "j_p": jp.tolist(),
            "weights": w.tolist(),
            "direction": f.tolist(),
            "w_dot": wd.tolist(),
            "pinv": pinv.tolist(),
            "nullspace": n.tolist(),
            "x_dot_d_eff": float(g @ pinv @ wd),
            "k_n": float(g @ n @ g),
            "k_t": float(g @ pinv @ jw @ g),
            "k_j": float(g @ g),
            "sigma_min": float(sigma),
        }
    )

T, D, F0 = 0.1837, 0.1633, 10.0
ts = np.linspace(0.0, 0.25, 26)
sol = solve_ivp(
    lambda t, y: [-(2 * D / T) * y[0] - y[1] / T**2, y[0]],
    (0.0, 0.25),
    [F0, 0.0],
    t_eval=ts,
    rtol=1e-11,
    atol=1e-12,
)
response = {"t": ts.tolist(), "force": sol.y[0].tolist(), "T": T, "d": D, "f0": F0}

out = pathlib.Path(__file__).with_name("rmrc_oracle.json")
out.write_text(json.dumps({"cases": cases, "response": response}, indent=1) + "\n")
print(f"wrote {out}")
