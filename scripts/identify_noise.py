"""Bias and spread of `unicycle.identify.fit` against the measurement noise (the table of
docs/identification.md).

The ride: PATTERN 2 (the paper's controller) for 5 s at dt = 5 ms with four parameters off
Table 1 (m_b +5 %, I_t[2] -5 %, f_psi +8 %, f_eta -7 %); its 12-states get gaussian noise of
each level, a fresh draw per seed; every fit starts from Table 1. Per level, method and
parameter: the bias (mean relative error over the seeds), the spread (their standard
deviation) and the mean of the standard errors fit reports (relative), which the spread
should match where the linearization holds.

    python scripts/identify_noise.py [--seeds 8] [--levels 1e-6 1e-5 1e-4 1e-3]
        [--methods one-step multiple-shooting] [--json benchmarks/results/identify_noise.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import unicycle
from unicycle.identify import fit
from unicycle.linearize import diff_state
from unicycle.params import FIELDS

DT = 0.005
FREE = ["m_b", "I_t[2]", "f_psi", "f_eta"]
TRUE = unicycle.Params().replace(m_b=3.5 * 1.05, I_t=(0.108, 0.108, 0.216 * 0.95),
                                 f_psi=0.25 * 1.08, f_eta=0.2 * 0.93)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--levels", type=float, nargs="+", default=[1e-6, 1e-5, 1e-4, 1e-3])
    ap.add_argument("--methods", nargs="+", default=["one-step", "multiple-shooting"])
    ap.add_argument("--json", default=None, help="also write the numbers here")
    a = ap.parse_args(argv)
    traj = unicycle.simulate(unicycle.Pattern2(), t_final=5.0, dt=DT, params=TRUE)
    clean = diff_state(np.concatenate([traj.q, traj.qd], axis=1))
    true = np.array([TRUE.to_array()[FIELDS.index(k)] for k in FREE])
    rows = []
    print("| noise | method | " + " | ".join(f"{k} bias / spread / stderr" for k in FREE)
          + " | s per fit |")
    print("|---|---|" + "---|" * (len(FREE) + 1))
    for level in a.levels:
        for method in a.methods:
            errs, ses, took = [], [], []
            for seed in range(a.seeds):
                x = clean + np.random.default_rng(seed).normal(0, level, clean.shape)
                t0 = time.perf_counter()
                res = fit(x, traj.u, dt=DT, free=FREE, method=method)
                took.append(time.perf_counter() - t0)
                errs.append([(res.values[k] - t) / t for k, t in zip(FREE, true)])
                ses.append([res.stderr[k] / t for k, t in zip(FREE, true)])
            errs, ses = np.array(errs), np.array(ses)
            row = {"noise": level, "method": method, "seconds": float(np.mean(took)),
                   "bias": dict(zip(FREE, errs.mean(0).tolist())),
                   "spread": dict(zip(FREE, errs.std(0, ddof=1).tolist())),
                   "stderr": dict(zip(FREE, ses.mean(0).tolist()))}
            rows.append(row)
            cells = [f"{row['bias'][k]:+.1e} / {row['spread'][k]:.1e} / {row['stderr'][k]:.1e}"
                     for k in FREE]
            print(f"| {level:g} | {method} | " + " | ".join(cells)
                  + f" | {row['seconds']:.2f} |", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"seeds": a.seeds, "free": FREE, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
