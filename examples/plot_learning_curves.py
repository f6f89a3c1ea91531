"""Learning curves against training wall-clock seconds: the recorded SHAC and PPO curves of
docs/figures, from their curve.csv files, on the same axes.

    python examples/plot_learning_curves.py --shac docs/figures/rl_ride_shac_curve.csv \
        --ppo docs/figures/rl_ride_ppo_b2b_curve.csv --mark 218.81 \
        --out docs/figures/rl_ride_shac_vs_ppo.png
    python examples/plot_learning_curves.py --shac docs/figures/rl_balance_shac_curve.csv \
        --ppo docs/figures/rl_balance_ppo_b2b_curve.csv \
        --title "unicycle/Balance-v1, from scratch" --out docs/figures/rl_balance_shac_vs_ppo.png

The SHAC curves are the torch SHAC learner's, recorded before it was retired (docs/rl.md,
"Learning from the gradients"); the PPO curves are examples/train_ppo.py's (its curve.csv).
Both scored 20 held-out episodes (seeds 1000..1019) along the way, not counted as training
time: falls, and for Ride the mean |v_err| and |heading_err| over each episode's last 5 s (a
fallen episode with its last 5 s before the fall).
"""

from __future__ import annotations

import argparse
import csv

import numpy as np


def read(path, wall="wall_s"):
    with open(path) as f:
        rows = [r for r in csv.DictReader(f) if r.get("eval_falls", "nan") not in ("", "nan")]
    get = lambda k: np.array([float(r[k]) for r in rows])  # noqa: E731
    return {"wall": get(wall), "falls": get("eval_falls"), "v": get("eval_v_err"),
            "h": get("eval_heading_err")}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shac", required=True)
    ap.add_argument("--ppo", required=True)
    ap.add_argument("--shac-name", default="SHAC (torch)",
                    help="the SHAC curve's name in the legends")
    ap.add_argument("--title", default="unicycle/Ride-v1, from scratch")
    ap.add_argument("--out", required=True)
    ap.add_argument("--mark", type=float, default=None,
                    help="SHAC's training second where its window lengthens (a vertical line)")
    ap.add_argument("--mark-label", default="SHAC: h 32 -> 128")
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, p = read(args.shac), read(args.ppo)
    ride = np.isfinite(s["v"]).any()
    fig, ax = plt.subplots(1, 2 if ride else 1, figsize=(12 if ride else 5.5, 3.6), squeeze=False)
    ax = ax[0]
    ax[0].plot(s["wall"], s["falls"], "o-", ms=3, color="C3",
               label=f"{args.shac_name}, exact gradients")
    ax[0].plot(p["wall"], p["falls"], "s--", ms=3, color="C0", label="PPO (SB3)")
    ax[0].set(xlabel="training wall-clock (s)", ylabel="held-out episodes that fell (of 20)",
              title=args.title)
    ax[0].legend(fontsize=8)
    if ride:
        for d, name, m, ls in ((s, args.shac_name, "o", "-"), (p, "PPO", "s", "--")):
            ax[1].plot(d["wall"], d["v"], marker=m, ls=ls, ms=3, color="C0",
                       label=f"{name} |v_err| (m/s)")
            ax[1].plot(d["wall"], d["h"], marker=m, ls=ls, ms=3, color="C1",
                       label=f"{name} |heading_err| (rad)")
        ax[1].axhline(0.05, color="gray", lw=0.8, ls=":", label="target (0.05)")
        ax[1].set(xlabel="training wall-clock (s)", yscale="log",
                  ylabel="mean over the last 5 s\n(20 held-out episodes)")
        ax[1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    if args.mark is not None:
        for a in ax:
            a.axvline(args.mark, color="C3", lw=0.8, ls="-.", label=args.mark_label)
        ax[-1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0) if ride else None)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)


if __name__ == "__main__":
    main()
