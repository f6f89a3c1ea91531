"""The peer a user would write first: the same model, vectorized with NumPy.

The equations are the generated ones (csrc/gen/dynamics_gen.c's full form and csrc/gen/lanes_gen.h's
loop kernels at one lane, produced by csrc/gen/derive.py),
translated line by line into NumPy statements over a leading batch axis; the KKT system is
solved with batched ``np.linalg.solve`` on the full 17x17 matrix, Runge-Kutta-Gill and the
knee projection are the C core's algorithms written with arrays. One source of truth for the
physics, two implementations of the numerics: tests/test_batch_peers.py checks they agree.
"""

from __future__ import annotations

import math
import pathlib
import re

import numpy as np

from unicycle.params import FIELDS, Params

GEN = pathlib.Path(__file__).resolve().parents[1] / "csrc" / "gen" / "dynamics_gen.c"
LANES = GEN.with_name("lanes_gen.h")
NQ, NC, NX = 11, 6, 22
X0, Y0, PSI, ALPHA, GAMMA, BETA, TH1, TH2, TH3, TH4, ETA = range(11)
FRICTION = {PSI: "f_psi", ALPHA: "f_alpha", BETA: "f_beta", TH1: "f_th1", TH2: "f_th2",
            TH3: "f_th3", TH4: "f_th4", ETA: "f_eta"}
S = 1 / math.sqrt(2)
RKG_A = ((), (0.5,), (-0.5 + S, 1 - S), (0.0, -S, 1 + S))
RKG_B = (1 / 6, (2 - 2 * S) / 6, (2 + 2 * S) / 6, 1 / 6)


def _translate(source: str, name: str) -> str:
    """The body of the generated C function `name` (dynamics_gen.c's ucg_..., or a lane
    kernel UCL_FN(name) of lanes_gen.h, p[k] the k-th double of ucParams) as a NumPy
    function."""
    m = re.search(r"(?:void " + name + r"|UCL_FN\(" + name + r"\))\(([^)]*)\)\n\{\n(.*?)\n\}",
                  source, re.DOTALL)
    if not m:
        raise RuntimeError(f"{name} not found in {GEN.parent}")
    args = [a.split("*")[-1].strip() for a in m.group(1).split(",")]
    lines = [f"def {name}({', '.join(args)}):"]
    for stmt in m.group(2).splitlines():
        stmt = stmt.strip().rstrip(";")
        if not stmt or stmt.startswith("/*"):
            continue
        stmt = re.sub(r"const (double|ucl_d) ", "", stmt)
        stmt = re.sub(r"UCL_SPLAT\((.*)\)$", r"\1", stmt)
        stmt = re.sub(r"p->(\w+)(\[\d\])?", lambda g: f'p["{g.group(1)}{g.group(2) or ""}"]',
                      stmt)
        stmt = re.sub(r"\bp\[(\d+)\]", lambda g: f'p["{FIELDS[int(g.group(1))]}"]', stmt)
        stmt = re.sub(r"\b(q|qd|sc)\[(\d+)\]", r"\1[:, \2]", stmt)
        stmt = re.sub(r"^(\w+)\[(\d+)\] =", r"\1[:, \2] =", stmt)
        stmt = re.sub(r"\b(pow|cos|sin|sqrt)\(", r"_\1(", stmt)
        lines.append("    " + stmt)
    return "\n".join(lines) + "\n"


def _load():
    ns = {"_pow": np.power, "_cos": np.cos, "_sin": np.sin, "_sqrt": np.sqrt}
    for path, name in ((GEN, "ucg_mass_bias"), (LANES, "loop"), (LANES, "loop_jacobian"),
                       (LANES, "loop_bias")):
        exec(compile(  # noqa: S102 -- our own generated code
            _translate(path.read_text(), name), f"<numpy peer: {name}>", "exec"), ns)
    return ns


_GEN = _load()
# the generator's nine angles (csrc/gen/derive.py ANGLES, csrc/dynamics.c uci_trig)
_ANGLES = ((PSI,), (ALPHA,), (GAMMA,), (BETA,), (ETA,), (BETA, TH1), (PSI, TH2), (BETA, TH3),
           (PSI, TH4))


def _trig(q):
    """sc[:, 2k], sc[:, 2k + 1] = sin, cos of the k-th angle."""
    a = np.stack([q[:, i[0]] if len(i) == 1 else q[:, i[0]] + q[:, i[1]] for i in _ANGLES], 1)
    sc = np.empty((len(q), 18))
    sc[:, 0::2], sc[:, 1::2] = np.sin(a), np.cos(a)
    return sc


class NumpyBatch:
    """n unicycles with per-env parameters (an (n, 37) or (37,) table), NumPy arrays."""

    def __init__(self, params_table, n):
        table = np.broadcast_to(np.asarray(params_table, dtype=np.float64), (n, len(FIELDS)))
        self.n = n
        self.p = {name: np.ascontiguousarray(table[:, k]) for k, name in enumerate(FIELDS)}
        self.friction = np.zeros((n, NQ))
        for i, name in FRICTION.items():
            self.friction[:, i] = self.p[name]
        self.proj_tol, self.proj_iter = 1e-13, 12

    # ---------------------------------------------------------------- dynamics
    def mass_bias(self, q, qd):
        n = len(q)
        M, h = np.zeros((n, NQ * NQ)), np.zeros((n, NQ))
        _GEN["ucg_mass_bias"](self.p, _trig(q), qd, M, h)
        M = M.reshape(n, NQ, NQ)
        M = M + np.triu(M, 1).transpose(0, 2, 1)
        return M, h + self.friction * qd

    def constraint_jacobian(self, q):
        n = len(q)
        J = np.zeros((n, 4 * NQ))
        _GEN["loop_jacobian"](self.p, _trig(q), J)
        A = np.zeros((n, NC, NQ))
        A[:, :4] = J.reshape(n, 4, NQ)
        r = self.p["r_w"]
        A[:, 4, X0] = 1
        A[:, 4, PSI] = -r * np.cos(q[:, ALPHA])
        A[:, 5, Y0] = 1
        A[:, 5, PSI] = -r * np.sin(q[:, ALPHA])
        return A

    def constraint_bias(self, q, qd):
        b = np.zeros((len(q), NC))
        _GEN["loop_bias"](self.p, _trig(q), qd, b)
        w = self.p["r_w"] * qd[:, PSI] * qd[:, ALPHA]
        b[:, 4] = w * np.sin(q[:, ALPHA])
        b[:, 5] = -w * np.cos(q[:, ALPHA])
        return b

    def accelerations(self, q, qd, Q):
        """qdd (n, 11) from the full KKT system, batched np.linalg.solve."""
        M, h = self.mass_bias(q, qd)
        A = self.constraint_jacobian(q)
        b = self.constraint_bias(q, qd)
        n = len(q)
        K = np.zeros((n, NQ + NC, NQ + NC))
        K[:, :NQ, :NQ] = M
        K[:, :NQ, NQ:] = -A.transpose(0, 2, 1)
        K[:, NQ:, :NQ] = A
        rhs = np.concatenate([Q - h, -b], axis=1)
        return np.linalg.solve(K, rhs[..., None])[..., 0][:, :NQ]

    # ------------------------------------------------------------- projection
    def _loop_blocks(self, q):
        J = np.zeros((len(q), 4 * NQ))
        _GEN["loop_jacobian"](self.p, _trig(q), J)
        return J.reshape(len(q), 4, NQ)

    @staticmethod
    def _solve2(J, rows, a, b, y):
        B00, B01 = J[:, rows[0], a], J[:, rows[0], b]
        B10, B11 = J[:, rows[1], a], J[:, rows[1], b]
        det = B00 * B11 - B01 * B10
        return (B11 * y[:, 0] - B01 * y[:, 1]) / det, (B00 * y[:, 1] - B10 * y[:, 0]) / det

    def project(self, x):
        q, qd = x[:, :NQ], x[:, NQ:]
        for _ in range(self.proj_iter + 1):
            c = np.zeros((len(q), 4))
            _GEN["loop"](self.p, _trig(q), c)
            todo = np.max(np.abs(c), axis=1) > self.proj_tol
            if not todo.any():
                break
            J = self._loop_blocks(q)
            for k, (a, b) in enumerate(((TH1, TH2), (TH3, TH4))):
                dx0, dx1 = self._solve2(J, (2 * k, 2 * k + 1), a, b, c[:, 2 * k:2 * k + 2])
                q[todo, a] -= dx0[todo]
                q[todo, b] -= dx1[todo]
        J = self._loop_blocks(q)
        r = self.p["r_w"]
        qd[:, X0] = r * qd[:, PSI] * np.cos(q[:, ALPHA])
        qd[:, Y0] = r * qd[:, PSI] * np.sin(q[:, ALPHA])
        for k, (a, b) in enumerate(((TH1, TH2), (TH3, TH4))):
            rows = J[:, 2 * k:2 * k + 2]
            y = -(rows[:, :, PSI] * qd[:, PSI, None] + rows[:, :, BETA] * qd[:, BETA, None])
            qd[:, a], qd[:, b] = self._solve2(J, (2 * k, 2 * k + 1), a, b, y)
        return x

    # ------------------------------------------------------------------ step
    def step(self, x, Q, dt):
        """x (n, 22) advanced by one Runge-Kutta-Gill step of dt with Q held, then projected."""
        k = []
        for s in range(4):
            y = x.copy()
            for j, a in enumerate(RKG_A[s]):
                if a:
                    y += (dt * a) * k[j]
            k.append(np.concatenate([y[:, NQ:], self.accelerations(y[:, :NQ], y[:, NQ:], Q)],
                                    axis=1))
        x = x + dt * (RKG_B[0] * k[0] + RKG_B[1] * k[1] + RKG_B[2] * k[2] + RKG_B[3] * k[3])
        return self.project(x)


def default_batch(n):
    return NumpyBatch(Params().to_array(), n)
