"""A simulated run: times, states, held torques, constraint residuals, energy."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import _core
from .model import ACTUATORS, COORDS, IDX, NQ, actuation_code
from .params import Params

#: the roll angle below which the lateral motion counts as settled (rad)
ROLL_SETTLED = 1e-3

_FRICTION = {"psi": "f_psi", "alpha": "f_alpha", "beta": "f_beta", "th1": "f_th1",
             "th2": "f_th2", "th3": "f_th3", "th4": "f_th4", "eta": "f_eta"}


def _finite_or_none(v):
    return None if v is None or not math.isfinite(v) else float(v)


@dataclasses.dataclass
class Trajectory:
    """One run of `unicycle.simulate`.

    `t` (n+1,), `q` and `qd` (n+1, 11) in `COORDS` order, `u` (n, nu): the motor
    torques held over step k (from t[k] to t[k+1]) in `ACTUATORS[actuation]` order,
    `residual` (n+1, 2): max |c(q)| (m) and max |A(q) qd| (m/s) after each step,
    `energy` (n+1,): kinetic plus potential (J). `status` is 'ok', 'fell' (|gamma| or
    |beta| passed `tilt_limit`, the run stopped there), 'controller_error' (the partial
    run attached to a controller's exception by `simulate`), 'unconverged' (a `plan` kept
    with ``require_converged=False``) or the name of a core error.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    residual: np.ndarray
    energy: np.ndarray
    actuation: str
    status: str = "ok"
    t_final: float = 0.0
    tilt_limit: float = 1.0
    label: str = ""
    params: Params = dataclasses.field(default_factory=Params)
    #: (n, 2) for a controller with a `reference` (the MPC): the commanded speed (m/s) and
    #: heading (rad, unwrapped) of each step; None otherwise
    command: np.ndarray | None = None

    def __repr__(self):
        """one line (the dataclass's own would print every array)"""
        n = len(self.t)
        span = f", t = {self.t[0]:g} .. {self.t[-1]:g} s" if n else ""
        name = self.label or self.actuation
        return f"Trajectory({name!r}, {n} samples{span}, status {self.status!r})"

    def _repr_mimebundle_(self, include=None, exclude=None):
        """Jupyter's rich display of a cell's value: the 3-D view (`unicycle.view.mimebundle`:
        plotly's JSON and an HTML fallback that nbconvert keeps), or only the text where the
        view cannot be drawn (plotly missing, no samples)."""
        try:
            from .view import mimebundle

            return mimebundle(self)
        except (ImportError, ValueError):
            return {"text/plain": repr(self)}

    # ---------------------------------------------------------------- access
    def __len__(self):
        """The number of recorded times (steps + 1)."""
        return len(self.t)

    def coord(self, name: str) -> np.ndarray:
        """One coordinate over the recorded times (n+1,), by its `COORDS` name: 'x0', 'y0'
        (m), 'psi', 'alpha', 'gamma', 'beta', 'th1'..'th4', 'eta' (rad)."""
        return self.q[:, IDX[name]]

    def rate(self, name: str) -> np.ndarray:
        """One coordinate's rate over the recorded times (n+1,), e.g. rate('psi') (rad/s)."""
        return self.qd[:, IDX[name]]

    def speed(self) -> np.ndarray:
        """The forward (rolling) speed r_w psi' (m/s) over the recorded times."""
        return self.params.r_w * self.rate("psi")

    def torque(self, name: str) -> np.ndarray:
        """One actuator's torque over the steps (n,), e.g. 'tau_th1'."""
        names = ACTUATORS[self.actuation]
        if name not in names:
            raise KeyError(f"{name!r}: actuation {self.actuation!r} has {names}")
        return self.u[:, names.index(name)]

    @property
    def upright(self) -> bool:
        """True when the run went to `t_final` without a fall or an error (a Python bool)."""
        return bool(self.status == "ok" and self.t[-1] >= self.t_final - 1e-9)

    @property
    def fall_time(self) -> float | None:
        """When the run stopped on a fall (s), None if it did not fall."""
        return float(self.t[-1]) if self.status == "fell" else None

    # ---------------------------------------------------------------- numbers
    def roll_settle_time(self, tol: float = ROLL_SETTLED) -> float | None:
        """First time after which |gamma| stays below `tol` to the end; None if never."""
        g = np.abs(self.coord("gamma"))
        if not self.upright or g[-1] >= tol:
            return None
        above = np.nonzero(g >= tol)[0]
        return 0.0 if len(above) == 0 else float(self.t[above[-1] + 1])

    def energy_balance(self) -> dict:
        """E(end) - E(0) against the motors' work minus the friction dissipation.

        Work and dissipation are trapezoid sums over the recorded steps, so `defect`
        is the integration error of both (O(dt^2)), not only the simulator's."""
        Q = np.zeros((len(self.u), NQ))
        code = actuation_code(self.actuation)
        for k, u in enumerate(self.u):
            Q[k] = _core.actuate(code, u)
        dt = np.diff(self.t)
        work = float(np.sum(dt * 0.5 * np.einsum("ij,ij->i", Q, self.qd[:-1] + self.qd[1:])))
        f = np.zeros(NQ)
        for c, field in _FRICTION.items():
            f[IDX[c]] = getattr(self.params, field)
        p = (self.qd**2) @ f
        dissipated = float(np.sum(dt * 0.5 * (p[:-1] + p[1:])))
        dE = float(self.energy[-1] - self.energy[0])
        return {"E0": float(self.energy[0]), "E_end": float(self.energy[-1]), "delta_E": dE,
                "work_in": work, "dissipated": dissipated, "defect": dE - work + dissipated}

    def summary(self) -> dict:
        """The reproduction table's row: SI units, radians; None where undefined."""
        names = ACTUATORS[self.actuation]
        peak = {n: float(np.max(np.abs(self.u[:, i]))) if len(self.u) else 0.0
                for i, n in enumerate(names)}
        legs = [peak[n] for n in ("tau_th1", "tau_th2", "tau_th3", "tau_th4") if n in peak]
        beta, psid = self.coord("beta"), self.rate("psi")
        return {
            "pattern": self.label or self.actuation,
            "upright": bool(self.upright),
            "status": self.status,
            "t_end": float(self.t[-1]),
            "beta_min": float(beta.min()),
            "beta_max": float(beta.max()),
            "beta_abs_max": float(np.abs(beta).max()),
            "beta_range": float(beta.max() - beta.min()),
            "roll_settle_s": _finite_or_none(self.roll_settle_time()),
            "gamma_final": float(self.coord("gamma")[-1]),
            "alpha_final": float(self.coord("alpha")[-1]),
            "psid_min": float(psid.min()),
            "psid_max": float(psid.max()),
            "psid_final": float(psid[-1]),
            "tau_leg_peak": max(legs) if legs else 0.0,
            "tau_eta_peak": peak.get("tau_eta", 0.0),
            "tau_psi_peak": peak.get("tau_psi", 0.0),
            "tau_peak": peak,
            "residual_max": float(self.residual.max()),
        }

    # ---------------------------------------------------------------- output
    def plot(self, path=None, title: str | None = None):
        """The six panels of Fig. 7 / Fig. 8; saved to `path` when given. Returns the figure.
        A motion run (`command` recorded: the MPC) draws the commanded heading and speed
        over the yaw and the forward speed (m/s), without the first-0.6-s insets."""
        from .plot import plot_trajectory

        return plot_trajectory(self, path=path, title=title)

    def plot_track(self, path=None, file=None, title: str | None = None):
        """The ground track (x0, y0 of the wheel's contact point, metres, equal axes) with
        its start and end, over `path` (a `unicycle.paths` path) when given, with the RMS
        cross-track error; saved to `file` when given. Returns the figure."""
        from .plot import plot_track

        return plot_track(self, route=path, path=file, title=title)

    def plot_phase(self, path=None):
        """The pitch phase portrait, beta against beta' (`unicycle.plot.plot_phase`)."""
        from .plot import plot_phase

        return plot_phase(self, path=path)

    def show(self, *others, **kw):
        """The interactive 3-D view inline in Jupyter, this ride and any `others` side by side
        (`unicycle.view.figure`'s options; needs `pip install "unicycle[view]"`)."""
        from .view import show

        return show(self, *others, **kw)

    def to_html(self, path, *others, **kw):
        """The same view as one self-contained HTML file at `path` (plotly.js inside: opens
        offline; `unicycle.view.to_html`)."""
        from .view import to_html

        to_html(path, self, *others, **kw)

    def to_npz(self, path) -> None:
        """Every field to a compressed .npz file (`from_npz` reads it back)."""
        np.savez_compressed(path, t=self.t, q=self.q, qd=self.qd, u=self.u,
                            residual=self.residual, energy=self.energy,
                            actuation=self.actuation, status=self.status, label=self.label,
                            t_final=self.t_final, tilt_limit=self.tilt_limit,
                            params=self.params.to_array())

    @classmethod
    def from_npz(cls, path) -> Trajectory:
        """The Trajectory that `to_npz` wrote to `path`."""
        d = np.load(path)
        return cls(t=d["t"], q=d["q"], qd=d["qd"], u=d["u"], residual=d["residual"],
                   energy=d["energy"], actuation=str(d["actuation"]), status=str(d["status"]),
                   label=str(d["label"]), t_final=float(d["t_final"]),
                   tilt_limit=float(d["tilt_limit"]), params=Params.from_array(d["params"]))

    def to_csv(self, path) -> None:
        """One row per recorded time; torques of the step that starts there (last row: NaN)."""
        names = ACTUATORS[self.actuation]
        u = np.vstack([self.u, np.full((1, len(names)), np.nan)])
        cols = (["t"] + list(COORDS) + [f"{c}_dot" for c in COORDS] + list(names)
                + ["loop_residual", "velocity_residual", "energy"])
        data = np.column_stack([self.t, self.q, self.qd, u, self.residual, self.energy])
        np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")
