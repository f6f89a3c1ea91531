"""Command line: ``python -m unicycle reproduce | fall | compare | linearize`` (or the
``unicycle`` console script, whose usage text names it so)."""

from __future__ import annotations

import argparse
import math
import os
import sys


def seconds(text):
    """argparse type of --t-final: a positive, finite number of seconds."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return value


def program_name(argv0=None):
    """How the user ran it: "python -m unicycle", or the console script's own name."""
    argv0 = sys.argv[0] if argv0 is None else argv0
    base = os.path.basename(argv0)
    return "python -m unicycle" if base in ("__main__.py", "-m", "", "-c") else base


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog=program_name(),
                                 description="Sheng & Yamafuji (1995) robot unicycle")
    sub = ap.add_subparsers(dest="cmd", required=True)
    fmt = dict(formatter_class=argparse.ArgumentDefaultsHelpFormatter)  # help shows defaults
    r = sub.add_parser("reproduce", **fmt, help="run the paper's Fig. 7 / Fig. 8 experiments, "
                                                "write the figures and summary.json")
    r.add_argument("--out", default="out", help="folder for the figures and summary.json")
    r.add_argument("--t-final", type=seconds, default=10.0, help="simulated time (s)")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    f = sub.add_parser("fall", **fmt,
                       help="the unforced robot from the paper's tilt until it falls")
    f.add_argument("--t-final", type=seconds, default=10.0, help="simulated time (s)")
    c = sub.add_parser("compare", **fmt, help="PATTERN 1, PATTERN 2 and LQR on one table")
    c.add_argument("--out", default=None, help="folder for compare.json and the LQR figure")
    c.add_argument("--t-final", type=seconds, default=10.0,
                   help="simulated time (s) of each run")
    sub.add_parser("linearize", **fmt, help="eigenvalues and controllability about upright")
    args = ap.parse_args(argv)

    if args.cmd in ("reproduce", "compare"):
        from ._compat import PLOT_HINT, matplotlib_missing

        if matplotlib_missing():  # the figures need it; the core's dependency is NumPy only
            print(f"{ap.prog} {args.cmd} draws figures and needs matplotlib: "
                  f"{PLOT_HINT}", file=sys.stderr)
            return 2
        import matplotlib

        matplotlib.use("Agg")  # files only; no display needed
    from . import reproduce as rp

    if args.cmd == "reproduce":
        rows = rp.reproduce(args.out, args.t_final, progress=False if args.no_progress else None)
        return 0 if all(r["upright"] for r in rows) else 1
    if args.cmd == "fall":
        rp.fall(args.t_final)
        return 0
    if args.cmd == "compare":
        rp.compare(args.out, args.t_final)
        return 0
    rp.linear_report()
    return 0


if __name__ == "__main__":
    sys.exit(main())
