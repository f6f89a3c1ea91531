"""The six panels of the paper's Fig. 7 / Fig. 8 for a `Trajectory` (matplotlib).

Saving to a file draws on a bare `matplotlib.figure.Figure` (Agg canvas): it needs no
display and leaves the user's pyplot backend alone. Without a path the figure comes
from pyplot, for interactive use.
"""

from __future__ import annotations

_LEGS = {"pattern1": ("tau_th1", "tau_th3"), "pattern2": ("tau_th2", "tau_th4"),
         "all": ("tau_th1", "tau_th2", "tau_th3", "tau_th4")}
_TEX = {"tau_th1": r"$\tau_{\theta 1}$ (link 1)", "tau_th2": r"$\tau_{\theta 2}$ (link 2)",
        "tau_th3": r"$\tau_{\theta 3}$ (link 3)", "tau_th4": r"$\tau_{\theta 4}$ (link 4)",
        "tau_psi": r"$\tau_\psi$ (wheel)", "tau_eta": r"$\tau_\eta$ (turntable)"}


def _figure(path):
    if path is None:
        import matplotlib.pyplot as plt

        return plt.figure(figsize=(11, 10))
    from matplotlib.figure import Figure

    return Figure(figsize=(11, 10))


def plot_trajectory(traj, path=None, title: str | None = None, dpi: int = 110):
    """Draws (a) pitch, (b) roll, (c) yaw, (d) wheel speed, (e) leg torques,
    (f) turntable torque against time; saves to `path` if given; returns the figure."""
    fig = _figure(path)
    axes = fig.subplots(3, 2, sharex=True)
    t = traj.t
    tu = t[:-1]  # torques are held from t[k] to t[k+1]
    series = [
        ("(a) pitch", r"$\beta$ (rad)", [(traj.coord("beta"), r"body pitch $\beta$")]),
        ("(b) roll", r"$\gamma$ (rad)", [(traj.coord("gamma"), r"roll $\gamma$")]),
        ("(c) yaw", r"$\alpha$ (rad)", [(traj.coord("alpha"), r"yaw $\alpha$")]),
        ("(d) wheel speed", r"$\dot\psi$ (rad/s)", [(traj.rate("psi"), r"wheel $\dot\psi$")]),
    ]
    for ax, (name, ylabel, lines) in zip(axes.flat[:4], series):
        for y, lab in lines:
            ax.plot(t, y, lw=1.0, label=lab)
        ax.set_title(name)
        ax.set_ylabel(ylabel)
    axes.flat[1].axhspan(-1e-3, 1e-3, color="0.85", zorder=0, label=r"$|\gamma| < 10^{-3}$")
    ax = axes.flat[4]
    for name in _LEGS[traj.actuation]:
        ax.step(tu, traj.torque(name), where="post", lw=0.9, label=_TEX[name])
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
    for ax in axes.flat:
        ax.grid(True, lw=0.3)
        ax.legend(loc="best", fontsize=8)
        if traj.status == "fell":
            ax.axvline(t[-1], color="r", ls=":", lw=1)
    for ax in axes[-1]:
        ax.set_xlabel("time t (s)")
    state = "upright" if traj.upright else f"{traj.status} at t = {t[-1]:.3f} s"
    fig.suptitle(title or f"{traj.label}: {state}", fontsize=12)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=dpi)
    return fig

