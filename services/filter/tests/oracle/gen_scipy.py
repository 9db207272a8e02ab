#!/usr/bin/env python3
"""Reference vectors for touchplan-filter, computed with scipy.

Run from anywhere (writes next to this script):

    pip install scipy
    python3 services/filter/tests/oracle/gen_scipy.py

Writes `scipy_reference.json`, which the Rust tests read with `include_str!` (CI has no Python).
Floats are written with Python's `repr`, which round-trips f64 exactly.
"""

import json
import os

import numpy as np
import scipy
from scipy import signal

FS = 1000.0
N_SAMPLES = 2000

# The four filters the tests replay sample by sample.
FILTERS = [
    ("butter", 8, 10.0),
    ("butter", 4, 10.0),
    ("butter", 3, 25.0),
    ("bessel", 4, 10.0),
]

# Design-only sweep: every supported order, both kinds, a few cutoffs and rates,
# to pin down section ordering and pole/zero pairing (odd orders included).
SWEEP_CUTOFFS = [(10.0, 1000.0), (120.0, 1000.0), (7.5, 250.0), (400.0, 1000.0)]


def design(kind, order, cutoff, fs):
    if kind == "butter":
        return signal.butter(order, cutoff, fs=fs, output="sos")
    # scipy's default normalisation for bessel is norm='phase'.
    return signal.bessel(order, cutoff, fs=fs, output="sos")


def main():
    t = np.arange(N_SAMPLES) / FS
    step = np.ones(N_SAMPLES)
    impulse = np.zeros(N_SAMPLES)
    impulse[0] = 1.0
    rng = np.random.default_rng(42)
    noise = rng.standard_normal(N_SAMPLES)
    # Linear chirp 0.1 Hz -> 100 Hz over the 2 s of the record.
    chirp = signal.chirp(t, f0=0.1, t1=t[-1], f1=100.0, method="linear")
    inputs = {"step": step, "impulse": impulse, "noise": noise, "chirp": chirp}

    filters = []
    for kind, order, cutoff in FILTERS:
        sos = design(kind, order, cutoff, FS)
        zi = signal.sosfilt_zi(sos)
        _, h = signal.sosfreqz(sos, worN=[10.0, 50.0], fs=FS)
        outputs = {}
        outputs_ss = {}
        for name, x in inputs.items():
            outputs[name] = signal.sosfilt(sos, x).tolist()
            y, _ = signal.sosfilt(sos, x, zi=zi * x[0])
            outputs_ss[name] = y.tolist()
        filters.append(
            {
                "kind": kind,
                "order": order,
                "cutoff_hz": cutoff,
                "sample_rate_hz": FS,
                "sos": sos.tolist(),
                "zi": zi.tolist(),
                "freqz_hz": [10.0, 50.0],
                "freqz_abs": np.abs(h).tolist(),
                "outputs": outputs,
                "outputs_steady_state": outputs_ss,
            }
        )

    sweep = []
    for kind in ("butter", "bessel"):
        for order in range(1, 17):
            for cutoff, fs in SWEEP_CUTOFFS:
                sweep.append(
                    {
                        "kind": kind,
                        "order": order,
                        "cutoff_hz": cutoff,
                        "sample_rate_hz": fs,
                        "sos": design(kind, order, cutoff, fs).tolist(),
                    }
                )

    out = {
        "generator": "gen_scipy.py",
        "scipy_version": scipy.__version__,
        "numpy_version": np.__version__,
        "n_samples": N_SAMPLES,
        "inputs": {k: v.tolist() for k, v in inputs.items()},
        "filters": filters,
        "sweep": sweep,
    }
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "scipy_reference.json")
    with open(path, "w") as f:
        json.dump(out, f, separators=(",", ":"))
        f.write("\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
