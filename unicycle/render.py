"""Drawing the unicycle: its 3-D geometry from a state, projected orthographically to 2-D.

`geometry(params, x)` gives the bodies as 3-D polylines (frames of docs/dynamics.md);
`Renderer` draws them with matplotlib, to an RGB array (Agg, no window) or to a window /
Jupyter output ("human").
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from .model import IDX, NQ

_T = np.linspace(0.0, 2 * np.pi, 33)


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def geometry(p, x):
    """3-D polylines (k, 3) of the wheel, cranks, legs, body and turntable of state `x` (22)."""
    q = {name: x[i] for name, i in IDX.items()}
    R = _rz(q["alpha"]) @ _rx(q["gamma"])
    P0 = np.array([q["x0"], q["y0"], 0.0])
    W = P0 + R @ [0, 0, p.r_w]
    Rw, Rb = R @ _ry(q["psi"]), R @ _ry(q["beta"])
    H = W + Rb @ [0, 0, p.e1]
    PR, PL = W + Rw @ [p.e3, 0, 0], W + Rw @ [-p.e3, 0, 0]
    K1 = H + R @ _ry(q["beta"] + q["th1"]) @ [2 * p.e2, 0, 0]
    K3 = H + R @ _ry(q["beta"] + q["th3"]) @ [2 * p.e2, 0, 0]
    top = W + Rb @ [0, 0, p.e6]
    Rt = Rb @ _rz(q["eta"])
    rim = W + (Rw @ np.stack([p.r_w * np.cos(_T), 0 * _T, p.r_w * np.sin(_T)])).T
    disc = top + (Rt @ np.stack([p.r_t * np.cos(_T), p.r_t * np.sin(_T), 0 * _T])).T
    arms = top + (Rt @ np.array([[-p.r_t, 0, 0], [p.r_t, 0, 0]]).T).T
    return {
        "rim": rim, "spoke": np.stack([W, W + Rw @ [0, 0, p.r_w]]),
        "cranks": np.stack([PL, W, PR]), "right_leg": np.stack([H, K1, PR]),
        "left_leg": np.stack([H, K3, PL]), "body": np.stack([W, H, top]),
        "turntable": disc, "arms": arms, "contact": P0,
    }


class Renderer:
    """Draws states with a camera following the wheel's contact point."""

    STYLE: ClassVar[dict] = {"rim": ("#333333", 3), "spoke": ("#333333", 1.5),
             "cranks": ("#777777", 2),
             "right_leg": ("#c0392b", 3), "left_leg": ("#2e86c1", 3), "body": ("#1e8449", 5),
             "turntable": ("#b9770e", 2), "arms": ("#b9770e", 3)}

    def __init__(self, params, size=(400, 400), azimuth=-60.0, elevation=15.0, human=False):
        try:
            import matplotlib
        except ImportError:
            from ._compat import PLOT_HINT

            try:
                from gymnasium.error import DependencyNotInstalled as missing
            except ImportError:
                missing = ImportError
            raise missing(f"rendering the unicycle needs matplotlib: {PLOT_HINT}") from None

        self.params, self.human = params, human
        az, el = np.radians(azimuth), np.radians(elevation)
        self._right = np.array([-np.sin(az), np.cos(az), 0.0])
        self._up = np.array([-np.sin(el) * np.cos(az), -np.sin(el) * np.sin(az), np.cos(el)])
        dpi = 100
        if human:
            import matplotlib.pyplot as plt

            self._inline = "inline" in matplotlib.get_backend().lower()
            self.fig = plt.figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
            FigureCanvasAgg(self.fig)
        ax = self.fig.add_axes((0, 0, 1, 1))
        ax.set_xlim(-0.75, 0.75)
        ax.set_ylim(-0.25, 1.25)
        ax.set_aspect("equal")
        ax.axis("off")
        self.ax = ax
        self._ground = [ax.plot([], [], color="#bbbbbb", lw=0.8)[0] for _ in range(10)]
        self._lines = {k: ax.plot([], [], color=c, lw=w, solid_capstyle="round")[0]
                       for k, (c, w) in self.STYLE.items()}
        self._heading = ax.plot([], [], color="#8e44ad", lw=2)[0]
        self._text = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=8)

    def _project(self, pts, centre):
        d = np.atleast_2d(pts) - centre
        return d @ self._right, d @ self._up

    def draw(self, x, command=()):
        """Draws state `x`; returns the frame as an (H, W, 3) uint8 array."""
        g = geometry(self.params, x)
        c = g["contact"]
        # a ground grid fixed in the world, so forward motion shows
        base = np.floor(c[:2] / 0.25) * 0.25
        for k, line in enumerate(self._ground):
            off = (k % 5 - 2) * 0.25
            if k < 5:
                a = np.array([[base[0] + off, base[1] - 0.5, 0], [base[0] + off, base[1] + 0.5, 0]])
            else:
                a = np.array([[base[0] - 0.5, base[1] + off, 0], [base[0] + 0.5, base[1] + off, 0]])
            line.set_data(*self._project(a, c))
        for k, line in self._lines.items():
            line.set_data(*self._project(g[k], c))
        if len(command) == 2:
            a = np.array([c, c + 0.4 * np.array([np.cos(command[1]), np.sin(command[1]), 0])])
            self._heading.set_data(*self._project(a, c))
        q, qd = x[:NQ], x[NQ:]
        self._text.set_text(f"pitch {q[IDX['beta']]:+.3f}  roll {q[IDX['gamma']]:+.3f} rad\n"
                            f"speed {self.params.r_w * qd[IDX['psi']]:+.2f} m/s")
        self.fig.canvas.draw()
        frame = np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()
        if self.human:
            self._show()
        return frame

    def _show(self):
        import matplotlib.pyplot as plt

        if self._inline:
            from IPython.display import clear_output, display

            clear_output(wait=True)
            display(self.fig)
        else:
            plt.pause(0.001)

    def close(self):
        if self.human:
            import matplotlib.pyplot as plt

            plt.close(self.fig)
