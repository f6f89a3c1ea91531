"""The six panels of the paper's Fig. 7 / Fig. 8 for a `Trajectory` (matplotlib).

Saving to a file draws on a bare `matplotlib.figure.Figure` (Agg canvas): it needs no
display and leaves the user's pyplot backend alone. Without a path the figure comes
from pyplot, for interactive use; in Jupyter it shows once, as the cell's value.
"""

from __future__ import annotations

import numpy as np

_LEGS = {"pattern1": ("tau_th1", "tau_th3"), "pattern2": ("tau_th2", "tau_th4"),
         "all": ("tau_th1", "tau_th2", "tau_th3", "tau_th4")}
_TEX = {"tau_th1": r"$\tau_{\theta 1}$ (link 1)", "tau_th2": r"$\tau_{\theta 2}$ (link 2)",
        "tau_th3": r"$\tau_{\theta 3}$ (link 3)", "tau_th4": r"$\tau_{\theta 4}$ (link 4)",
        "tau_psi": r"$\tau_\psi$ (wheel)", "tau_eta": r"$\tau_\eta$ (turntable)"}


#: the time span (s) of the zoomed insets on the roll, yaw and turntable panels
ZOOM_S = 0.6


def _zoom_inset(ax, t, y, span, color, step=False):
    ins = ax.inset_axes((0.42, 0.42, 0.55, 0.5))
    k = np.searchsorted(t, span, side="right")
    if step:
        ins.step(t[:k], y[:k], where="post", lw=0.9, color=color)
    else:
        ins.plot(t[:k], y[:k], lw=1.0, color=color)
    ins.set_xlim(0, span)
    ins.tick_params(labelsize=7)
    ins.grid(True, lw=0.3)
    ins.set_title(f"first {span:g} s", fontsize=7, pad=2)
    return ins


def _inline():
    import matplotlib

    return "inline" in matplotlib.get_backend().lower()


def _figure(path, size=(11, 10)):
    from ._compat import PLOT_HINT, matplotlib_missing

    if matplotlib_missing():
        raise ModuleNotFoundError(f"plotting needs matplotlib: {PLOT_HINT}", name="matplotlib")
    if path is None:
        import matplotlib.pyplot as plt

        return plt.figure(figsize=size)
    from matplotlib.figure import Figure

    return Figure(figsize=size)


def plot_trajectory(traj, path=None, title: str | None = None, dpi: int = 110):
    """Draws (a) pitch, (b) roll, (c) yaw, (d) wheel speed, (e) leg torques,
    (f) turntable torque against time; saves to `path` if given; returns the figure."""
    fig = _figure(path)
    axes = fig.subplots(3, 2, sharex=True)
    t = traj.t
    tu = t[:-1]  # torques are held from t[k] to t[k+1]
    motion = getattr(traj, "command", None) is not None and len(traj.command) > 0
    series = [
        ("(a) pitch", r"$\beta$ (rad)", [(traj.coord("beta"), r"body pitch $\beta$")]),
        ("(b) roll", r"$\gamma$ (rad)", [(traj.coord("gamma"), r"roll $\gamma$")]),
        ("(c) yaw", r"$\alpha$ (rad)", [(traj.coord("alpha"), r"yaw $\alpha$")]),
        ("(d) wheel speed", r"$\dot\psi$ (rad/s)", [(traj.rate("psi"), r"wheel $\dot\psi$")]),
    ]
    if motion:  # a ride: forward speed in m/s, as it is commanded
        series[3] = ("(d) forward speed", r"$r_w \dot\psi$ (m/s)",
                     [(traj.params.r_w * traj.rate("psi"), r"speed $r_w\dot\psi$")])
    for ax, (name, ylabel, lines) in zip(axes.flat[:4], series):
        for y, lab in lines:
            ax.plot(t, y, lw=1.0, label=lab)
        ax.set_title(name)
        ax.set_ylabel(ylabel)
    if motion:
        for k, col, lab in ((2, 1, "commanded heading"), (3, 0, "commanded speed")):
            axes.flat[k].step(tu, traj.command[:, col], where="post", lw=1.0, ls="--",
                              color="k", label=lab)
    axes.flat[1].axhspan(-1e-3, 1e-3, color="0.85", zorder=0, label=r"$|\gamma| < 10^{-3}$")
    ax = axes.flat[4]
    curves = []  # [torque, names]: a leg torque equal to one drawn already joins its names
    for name in _LEGS[traj.actuation]:
        tau = traj.torque(name)
        same = next((c for c in curves if np.array_equal(c[0], tau)), None)
        if same is None:
            curves.append([tau, [name]])
        else:  # PATTERN 2: tau_th2 = tau_th4 (eq. (23)), one curve with both names
            same[1].append(name)
    for tau, names in curves:
        label = _TEX[names[0]] if len(names) == 1 else (
            " = ".join(_TEX[n].split(" (")[0] for n in names)
            + f" (links {', '.join(n[-1] for n in names)})")
        ax.step(tu, tau, where="post", lw=0.9, label=label)
    if traj.actuation in ("pattern2", "all"):
        ax.step(tu, traj.torque("tau_psi"), where="post", lw=0.9, ls="--", color="k",
                label=_TEX["tau_psi"])
    ax.set_title("(e) leg torques" + (" and wheel torque" if traj.actuation != "pattern1"
                                      else ""))
    ax.set_ylabel("torque (N m)")
    ax = axes.flat[5]
    ax.step(tu, traj.torque("tau_eta"), where="post", lw=0.9, color="tab:red",
            label=_TEX["tau_eta"])
    ax.set_title("(f) turntable torque")
    ax.set_ylabel("torque (N m)")
    # what happens in the first fraction of a second (roll settling, the yaw swing, the
    # turntable's pulse) is a spike on a 10 s axis: a zoomed inset shows it
    zoom = min(ZOOM_S, t[-1])
    for k, (y, tt) in ((1, (traj.coord("gamma"), t)), (2, (traj.coord("alpha"), t)),
                       (5, (traj.torque("tau_eta"), tu))):
        if t[-1] > 4 * zoom and not motion:  # a ride's transients last seconds: no inset
            _zoom_inset(axes.flat[k], tt, y, zoom, color="tab:red" if k == 5 else "tab:blue",
                        step=k == 5)
    for k, ax in enumerate(axes.flat):
        ax.grid(True, lw=0.3)
        ax.legend(loc="lower right" if k in (1, 2, 5) and t[-1] > 4 * zoom and not motion
                  else "best",
                  fontsize=8)
        if traj.status == "fell":
            ax.axvline(t[-1], color="r", ls=":", lw=1)
    for ax in axes[-1]:
        ax.set_xlabel("time t (s)")
    state = "upright" if traj.upright else f"{traj.status} at t = {t[-1]:.3f} s"
    fig.suptitle(title or f"{traj.label}: {state}", fontsize=12)
    fig.tight_layout()
    return _finish(fig, path, dpi)


def _finish(fig, path, dpi):
    """Saves to `path`; in Jupyter (inline backend) hands the figure over to the caller: it
    is closed in pyplot so that it shows once, as the cell's value, and not a second time
    when the cell ends (`display(traj.plot())` shows it from the middle of a cell)."""
    if path is not None:
        fig.savefig(path, dpi=dpi)
    elif _inline():
        import matplotlib.pyplot as plt

        plt.close(fig)
    return fig


def plot_track(traj, route=None, path=None, title: str | None = None, dpi: int = 110):
    """The ground track of the wheel's contact point (x0, y0), equal axes, start and end
    marked, over `route` (a `unicycle.paths` path) when given; saved to `path` if given."""
    fig = _figure(path, size=(7, 6.5))
    ax = fig.subplots()
    x, y = traj.coord("x0"), traj.coord("y0")
    note = ""
    if route is not None:
        from .paths import cross_track

        ct = cross_track(traj, route)
        extra = float(np.max(np.hypot(x, y))) + 1.0
        pts = route.samples(extra=extra)
        ax.plot(pts[:, 0], pts[:, 1], color="0.6", lw=2.5, label="path", zorder=1)
        note = f"; cross-track RMS {np.sqrt(np.mean(ct ** 2)):.3f} m, max {ct.max():.3f} m"
    ax.plot(x, y, lw=1.2, color="tab:blue", label="wheel contact (x0, y0)", zorder=2)
    ax.plot(x[0], y[0], "o", color="tab:green", ms=6, label="start", zorder=3)
    ax.plot(x[-1], y[-1], "s" if traj.upright else "x", color="tab:red", ms=7,
            label="end" if traj.upright else traj.status, zorder=3)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x0 (m)")
    ax.set_ylabel("y0 (m)")
    ax.grid(True, lw=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or f"{traj.label}: ground track over {traj.t[-1]:g} s{note}",
                 fontsize=10)
    fig.tight_layout()
    return _finish(fig, path, dpi)


def plot_phase(trajs, path=None, dpi: int = 110, tail: float = 1.0, titles=None):
    """Pitch phase portraits, beta against beta' (one panel per trajectory): from the start
    (marked) the periodic forcing drives the pitch onto a bounded cycle, drawn bold over the
    last `tail` seconds (one period of the paper's 1 Hz forcing). It is the paper's "limit
    cycle" of the pitch; not a single closed orbit, since the crank phase (PATTERN 1's hip
    switching, PATTERN 2's speeding wheel) is not locked to the forcing. Saves to `path` if
    given; returns the figure."""
    trajs = list(trajs) if isinstance(trajs, (list, tuple)) else [trajs]
    fig = _figure(path, size=(5.2 * len(trajs), 4.6))
    axes = np.atleast_1d(fig.subplots(1, len(trajs)))
    titles = titles or [traj.label for traj in trajs]
    for ax, traj, title in zip(axes, trajs, titles):
        beta, betad, t = traj.coord("beta"), traj.rate("beta"), traj.t
        last = t >= t[-1] - tail
        ax.plot(beta, betad, lw=0.5, color="0.6", label=f"0 to {t[-1]:g} s")
        ax.plot(beta[last], betad[last], lw=1.6, color="tab:blue",
                label=f"last {tail:g} s (one forcing period)")
        ax.plot(beta[0], betad[0], "o", color="tab:red", ms=5, label="start")
        ax.set_xlabel(r"body pitch $\beta$ (rad)")
        ax.set_ylabel(r"pitch rate $\dot\beta$ (rad/s)")
        ax.set_title(title, fontsize=10)
        ax.grid(True, lw=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(r"Pitch phase portraits ($\beta$, $\dot\beta$): the bounded cycle the "
                 "periodic forcing holds", fontsize=12)
    fig.tight_layout()
    return _finish(fig, path, dpi)
