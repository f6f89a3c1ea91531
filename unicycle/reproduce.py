"""The paper's experiments (section 5, Figs. 7 and 8), the unforced fall, and the
comparison with an LQR design. Used by ``python -m unicycle``; importable as well."""

from __future__ import annotations

import json
import os

import numpy as np

from .control import Pattern1, Pattern2
from .model import Model
from .simulation import PAPER_TILT, simulate

#: the keys of summary.json, in table order (SI units, radians)
SUMMARY_KEYS = ("pattern", "upright", "beta_min", "beta_max", "roll_settle_s", "alpha_final",
                "psid_final", "tau_leg_peak", "tau_eta_peak")
FIGURES = {"pattern1": "fig7_pattern1.png", "pattern2": "fig8_pattern2.png"}
#: both runs' pitch phase portraits (beta, beta'), beyond the paper's figures
PHASE_FIGURE = "phase_pitch.png"
TITLES = {"pattern1": "Fig. 7 reproduced: PATTERN 1 (hips + turntable), paper's gains",
          "pattern2": "Fig. 8 reproduced: PATTERN 2 (wheel + ankles + turntable), paper's gains"}
#: initial tilts (alpha = beta = gamma, rad, at rest) tried by `max_recovered_tilt`
TILTS = tuple(np.round(np.arange(0.01, 0.301, 0.01), 2))


def paper_controllers():
    return {"pattern1": Pattern1(), "pattern2": Pattern2()}


def _fmt(v):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def format_table(rows, keys) -> str:
    cols = [[k] + [_fmt(r.get(k)) for r in rows] for k in keys]
    widths = [max(len(c) for c in col) for col in cols]
    lines = []
    for i in range(len(rows) + 1):
        lines.append("  ".join(col[i].rjust(w) for col, w in zip(cols, widths)))
        if i == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def run_paper(t_final: float = 10.0, progress=None):
    """{pattern: Trajectory} of both experiments from the paper's initial state."""
    return {name: simulate(c, t_final=t_final, progress=progress, label=name)
            for name, c in paper_controllers().items()}


def reproduce(out: str = "out", t_final: float = 10.0, progress=None, echo=print):
    """Runs Figs. 7 and 8, writes their PNGs, the pitch phase portraits (`PHASE_FIGURE`) and
    summary.json; returns the summary rows."""
    os.makedirs(out, exist_ok=True)
    runs = run_paper(t_final, progress)
    rows = []
    for name, traj in runs.items():
        path = os.path.join(out, FIGURES[name])
        traj.plot(path, title=TITLES[name] + (" - upright" if traj.upright else
                                              f" - FELL at t = {traj.t[-1]:.3f} s"))
        s = traj.summary()
        rows.append({k: s[k] for k in SUMMARY_KEYS} | {
            "beta_abs_max": s["beta_abs_max"], "beta_range": s["beta_range"],
            "psid_min": s["psid_min"], "psid_max": s["psid_max"],
            "tau_psi_peak": s["tau_psi_peak"], "tau_peak": s["tau_peak"],
            "status": s["status"], "t_end": s["t_end"], "residual_max": s["residual_max"],
            "figure": FIGURES[name]})
        echo(f"wrote {path}")
    from .plot import plot_phase

    path = os.path.join(out, PHASE_FIGURE)
    plot_phase(list(runs.values()), path,
               titles=[TITLES[name].split(": ")[1].split(",")[0] for name in runs])
    echo(f"wrote {path}")
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(rows, f, indent=2)
    echo(f"wrote {os.path.join(out, 'summary.json')}")
    echo("")
    echo(f"Sheng & Yamafuji (1995), section 5: from alpha = beta = gamma = {PAPER_TILT} rad at "
         f"rest, {t_final:g} s, dt = 1e-3 s (torques held over each step)")
    echo(format_table(rows, ("pattern", "upright", "beta_abs_max", "beta_min", "beta_max",
                             "beta_range", "roll_settle_s", "alpha_final", "psid_min",
                             "psid_max", "psid_final")))
    echo("")
    echo(format_table([r | r["tau_peak"] for r in rows],
                      ("pattern", "tau_th1", "tau_th3", "tau_psi", "tau_th2", "tau_th4",
                       "tau_eta")))
    echo("(peak |torque| per actuator, N m; roll settled = |gamma| < 1e-3 to the end)")
    for r in rows:
        if not r["upright"]:
            echo(f"NOTE: {r['pattern']} did not stay upright ({r['status']} at "
                 f"t = {r['t_end']:.3f} s): the paper's reading does not reproduce; see "
                 "docs/reproduction.md")
    return rows


def fall(t_final: float = 10.0, tilt: float = PAPER_TILT, echo=print):
    """The unforced robot from the paper's initial tilt, until it falls."""
    traj = simulate(None, t_final=t_final, label="unforced")
    e = traj.energy_balance()
    echo(f"unforced, from alpha = beta = gamma = {tilt} rad at rest:")
    if traj.status == "fell":
        echo(f"  fell (|beta| or |gamma| > {traj.tilt_limit} rad) at t = {traj.t[-1]:.3f} s: "
             f"beta = {traj.coord('beta')[-1]:.3f}, gamma = {traj.coord('gamma')[-1]:.3f} rad")
    else:
        echo(f"  status {traj.status} at t = {traj.t[-1]:.3f} s")
    echo(f"  energy: E0 = {e['E0']:.6f} J, E_end = {e['E_end']:.6f} J, friction dissipated "
         f"{e['dissipated']:.6f} J, balance defect {e['defect']:.3e} J")
    echo(f"  constraint residuals: max |c| = {traj.residual[:, 0].max():.3e} m, "
         f"max |A qd| = {traj.residual[:, 1].max():.3e} m/s")
    return traj, e


def max_recovered_tilt(controller, tilts=TILTS, t_final: float = 10.0):
    """(largest tilt such that every tried tilt up to it stays upright for t_final,
    {tilt: status}). Tilt: alpha = beta = gamma, at rest."""
    model = Model()
    best, status = 0.0, {}
    for tilt in tilts:
        traj = simulate(controller, t_final=t_final,
                        q0=model.assemble(alpha=tilt, beta=tilt, gamma=tilt), progress=False)
        status[float(tilt)] = traj.status if not traj.upright else "ok"
        if not traj.upright:
            break
        best = float(tilt)
    return best, status


def compare(out: str | None = None, t_final: float = 10.0, echo=print):
    """PATTERN 1, PATTERN 2 and the LQR on the same table."""
    from .linearize import RIDE_SPEED, lqr_controller

    lqr = lqr_controller(psid=RIDE_SPEED)[0]
    ctrls = paper_controllers() | {f"lqr (pattern2 motors, {RIDE_SPEED:g} rad/s)": lqr}
    rows = []
    for i, (name, c) in enumerate(ctrls.items()):
        # each controller: one run, then the tilt search (up to len(TILTS) more runs)
        echo(f"[{i + 1}/{len(ctrls)}] {name}: {t_final:g} s run, then the largest recovered "
             f"tilt ...")
        traj = simulate(c, t_final=t_final, progress=False, label=name)
        s = traj.summary()
        tilt, _ = max_recovered_tilt(c, t_final=t_final)
        rows.append({"controller": name, "upright": s["upright"],
                     "roll_settle_s": s["roll_settle_s"], "beta_range": s["beta_range"],
                     "psid_final": s["psid_final"], "tau_leg_peak": s["tau_leg_peak"],
                     "tau_psi_peak": s["tau_psi_peak"], "tau_eta_peak": s["tau_eta_peak"],
                     "max_tilt_rad": tilt})
        if out:
            os.makedirs(out, exist_ok=True)
            if name.startswith("lqr"):
                path = os.path.join(out, "lqr_pattern2.png")
                traj.plot(path, title=f"LQR on the PATTERN 2 motors about {RIDE_SPEED:g} rad/s")
                echo(f"wrote {path}")
    echo(f"from alpha = beta = gamma = {PAPER_TILT} rad at rest, {t_final:g} s; max_tilt_rad: "
         f"largest tilt (alpha = beta = gamma, step 0.01) recovered, every smaller one too")
    echo(format_table(rows, ("controller", "upright", "roll_settle_s", "beta_range",
                             "psid_final", "tau_leg_peak", "tau_psi_peak", "tau_eta_peak",
                             "max_tilt_rad")))
    if out:
        with open(os.path.join(out, "compare.json"), "w") as f:
            json.dump(rows, f, indent=2)
        echo(f"wrote {os.path.join(out, 'compare.json')}")
    return rows


def linear_report(echo=print):
    """Eigenvalues and controllability of the linearization at rest and when riding."""
    from .linearize import RIDE_SPEED, equilibrium, linearize

    model = Model()
    out = {}
    for act in ("pattern1", "pattern2", "all"):
        for psid in (0.0, RIDE_SPEED):
            z0, u0 = equilibrium(model, act, psid=psid)
            lin = linearize(model, act, z0, u0)
            ev = np.sort_complex(lin.eigenvalues)
            key = f"{act} at psi' = {psid:g}"
            out[key] = {"beta_eq": float(z0[3]), "u0": lin.u0.tolist(),
                        "eigenvalues": [complex(e) for e in ev],
                        "ctrb_rank": lin.controllability_rank(),
                        "uncontrollable": [complex(e) for e in lin.uncontrollable_modes()],
                        "unstable_controllable": lin.unstable_controllable()}
            echo(f"{key}: beta* = {z0[3]:.5f} rad, u0 = {np.round(lin.u0, 4).tolist()} N m")
            echo("  eigenvalues: " + ", ".join(f"{e.real:.4g}" + (f"{e.imag:+.4g}j" if e.imag
                                                                 else "") for e in ev))
            unc = [complex(round(e.real, 9) + 0.0, round(e.imag, 9) + 0.0)  # no "-1e-17"
                   for e in lin.uncontrollable_modes()]
            where = ", ".join(f"{e.real:.2g}" + (f"{e.imag:+.2g}j" if e.imag else "")
                              for e in unc)
            modes = (f"{len(unc)} uncontrollable mode{'s' if len(unc) != 1 else ''}"
                     + (f", eigenvalue {where} (PBH)" if unc else ""))
            echo(f"  controllability rank {out[key]['ctrb_rank']} of 10: {modes}; every "
                 f"unstable mode controllable: {out[key]['unstable_controllable']}")
    return out
