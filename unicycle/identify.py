"""System identification: the physical parameters of a recorded ride (docs/identification.md).

`fit(x, u, dt=..., free=[...])` finds the values of the `free` parameter slots that make the
model predict the recorded 12-states x (T+1, 12) (`unicycle.linearize.DIFF_STATES`) from the
recorded torques u (T, nu), by nonlinear least squares (`scipy.optimize.least_squares`) on
the exact derivatives of the step: `Batch.step_jacobians(..., wrt_params=True)` gives both
the state Jacobians and ds+/dp, the C core's forward mode, not differences.

Two formulations of the prediction error:

- ``"one-step"``: r_k = s_{k+1} - step(s_k, u_k; p) for every recorded step. Cheap (one
  batch call of T envs per evaluation), and well conditioned whatever the horizon: no
  prediction is longer than one step, so the robot's open-loop instability never enters.
- ``"multiple-shooting"``: the ride cut into segments of `segment` steps, each predicted
  from a start state of its own (extra unknowns, fitted with p) by rolling the model out;
  residuals are the predictions against the recording and the continuity defects between
  one segment's end and the next one's start. A prediction over many steps separates
  parameters whose one-step effects are below the noise, at the price of 12 unknowns per
  segment; the segments stay short enough that the unstable mode (5 /s) does not dominate.

Needs SciPy (``pip install 'unicycle[identify]'``); `import unicycle` never imports it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .batch import Batch, check_step
from .linearize import diff_state, full_state_diff
from .model import ACTUATORS
from .params import FIELDS, LAYOUT, NPARAM, RULES, Params

__all__ = ["METHODS", "Fit", "fit", "slots"]

#: the formulations of the prediction error `fit` takes
METHODS = ("one-step", "multiple-shooting")
NS = 12
#: a free direction whose singular value is below this fraction of the largest (of the
#: Jacobian with each column scaled by its slot's magnitude) is not identifiable
RCOND = 1e-7


def _least_squares():
    try:
        from scipy.optimize import least_squares
    except ImportError as e:  # pragma: no cover - exercised without scipy only
        raise ImportError("unicycle.identify needs SciPy: pip install 'unicycle[identify]'") \
            from e
    return least_squares


@dataclasses.dataclass(frozen=True)
class Fit:
    """What `fit` found.

    `params` the fitted `Params` (the slots not free are params0's); `free` the fitted slot
    names; `values` and `stderr` per slot (dict name -> float): the fitted value and its
    standard error, sqrt of the diagonal of sigma^2 (J^T J)^-1 at the optimum, sigma^2 the
    residual variance (sum r^2 / (residuals - unknowns)); `covariance` (k, k) that matrix
    in the order of `free`. `cost` = 0.5 sum r^2 (SciPy's), `residual_rms` sqrt(mean r^2);
    `iterations` the Jacobian evaluations; `nfev` the residual evaluations; `success` and
    `message` SciPy's. `start_states` (segments, 12) the fitted segment starts of
    ``"multiple-shooting"`` (None for ``"one-step"``)."""

    params: Params
    free: tuple
    values: dict
    stderr: dict
    covariance: np.ndarray
    cost: float
    residual_rms: float
    iterations: int
    nfev: int
    success: bool
    message: str
    method: str
    start_states: np.ndarray | None = None

    def __repr__(self):
        rows = ", ".join(f"{k}={self.values[k]:.6g}±{self.stderr[k]:.2g}" for k in self.free)
        return f"Fit({self.method}: {rows}; rms {self.residual_rms:.3g}, {self.iterations} it)"


def slots(names) -> list[int]:
    """The parameter-table columns of slot names ("m_b", "I_t[2]"; a triple's field name,
    "I_t", is its three slots), in the order given; ValueError naming an unknown one or a
    repeated one."""
    if isinstance(names, str):
        names = [names]
    try:
        names = list(names)
    except TypeError:
        raise TypeError(f"free: expected a sequence of slot names, got "
                        f"{type(names).__name__}") from None
    if not names:
        raise ValueError("free: expected at least one slot name")
    cols = []
    for name in names:
        if not isinstance(name, str):
            raise TypeError(f"free: expected slot names (str), got {name!r}")
        if name in FIELDS:
            new = [FIELDS.index(name)]
        elif name in LAYOUT:
            k, width = LAYOUT[name]
            new = list(range(k, k + width))
        else:
            raise ValueError(f"free: unknown slot {name!r}; the slots are {', '.join(FIELDS)}")
        for c in new:
            if c in cols:
                raise ValueError(f"free: {FIELDS[c]} named twice")
            cols.append(c)
    return cols


def _floats(a, name):
    try:
        a = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected an array of numbers") from None
    return a


def _check(x, u, dt, actuation, substeps, params0, weights, method, segment):
    if not isinstance(actuation, str) or actuation not in ACTUATORS:
        raise ValueError(f"actuation: expected one of {sorted(ACTUATORS)}, got {actuation!r}")
    nu = len(ACTUATORS[actuation])
    dt, substeps = check_step(dt, substeps)
    x = _floats(x, "x")
    if x.ndim != 2 or x.shape[1] != NS or x.shape[0] < 2:
        raise ValueError(f"x: expected shape (T+1, {NS}) with T >= 1 (the recorded 12-states, "
                         f"unicycle.linearize.DIFF_STATES), got {x.shape}")
    T = x.shape[0] - 1
    u = _floats(u, "u")
    if u.shape != (T, nu):
        raise ValueError(f"u: expected shape ({T}, {nu}) (T = {T} steps of the {nu} torques of "
                         f"{actuation!r}), got {u.shape}")
    for name, a in (("x", x), ("u", u)):
        bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
        if bad.size:
            raise ValueError(f"{name}: row {bad[0]} is not finite (NaN or inf); drop or "
                             f"interpolate the samples first")
    if params0 is None:
        params0 = Params()
    if not isinstance(params0, Params):
        raise TypeError(f"params0: expected a unicycle.Params, got {type(params0).__name__}")
    if weights is None:
        w = np.ones(NS)
    else:
        w = _floats(weights, "weights")
        if w.shape != (NS,) or not (np.isfinite(w).all() and (w > 0).all()):
            raise ValueError(f"weights: expected {NS} finite values > 0 (1 / the noise of each "
                             f"12-state component), got {weights!r}")
    if method not in METHODS:
        raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
    if isinstance(segment, bool) or not isinstance(segment, (int, np.integer)) or segment < 1:
        raise ValueError(f"segment: expected an int >= 1 (steps per shooting segment), got "
                         f"{segment!r}")
    return x, u, dt, substeps, params0, w, int(segment)


def _jacobians(batch, u):
    """(A, B, P, S, x_next, status) of every env of `batch` at its state under torques u:
    the C forward mode, ds+/dp (S (n, 12, 37)) with the state Jacobians"""
    return batch.step_jacobians(u, full=True, wrt_params=True)


class _Model:
    """The batch the residuals are evaluated on: its envs' parameters set per evaluation,
    its states assembled from 12-states (each with those parameters)."""

    def __init__(self, n, dt, actuation, substeps, base, cols):
        self.base, self.cols = base, cols
        self.b = Batch(n, params=np.tile(base, (n, 1)), dt=dt, substeps=substeps,
                       actuation=actuation, tilt_limit=(np.inf, np.inf))

    def table(self, theta):
        p = self.base.copy()
        p[self.cols] = theta
        return p

    def derivatives(self, theta, s, u, where, active=None):
        """(s' (n, 12), J_s (n, 12, 12), S (n, 12, k)) of the step from 12-states s under
        u with the free slots at theta: ds'/ds = [[I2, P_z], [0, A]], S = ds'/dp_free.
        A failed step of an env in `active` (None: all) raises, naming `where(env)`."""
        p = self.table(theta)
        try:
            Params.from_array(p)
        except ValueError as e:
            raise ValueError(f"fit: the parameters left their valid range ({e}); fix the slot "
                             f"or start closer") from None
        n = self.b.n
        self.b._set_params(np.ascontiguousarray(np.broadcast_to(p, (n, NPARAM))))
        self.b.reset(None, full_state_diff(self.b, s))
        A, B, P, S, xn, st = _jacobians(self.b, u)
        bad = np.flatnonzero((st != 0) if active is None else (st != 0) & active)
        if bad.size:
            i = int(bad[0])
            from . import _core
            raise ValueError(f"fit: the step from {where(i)} fails with these parameters "
                             f"({_core.STATUS[st[i]][1]})")
        Js = np.zeros((n, NS, NS))
        Js[:, 0, 0] = Js[:, 1, 1] = 1.0
        Js[:, :2, 2:] = P[:, :, :10]
        Js[:, 2:, 2:] = A
        return diff_state(xn), Js, S[:, :, self.cols]


def _scale(values):
    a = np.abs(values)
    return np.where(a > 0, a, 1.0)


def _one_step(model, x, u, w):
    T = u.shape[0]

    def where(i):
        return f"x[{i}]"

    def evaluate(theta):
        pred, _, S = model.derivatives(theta, x[:-1], u, where)
        r = (w * (x[1:] - pred)).ravel()
        J = -(w[None, :, None] * S).reshape(T * NS, -1)
        return r, J

    return evaluate


def _segments(T, L):
    starts = list(range(0, T, L))
    return np.array(starts), np.array([min(L, T - a) for a in starts])


def _shooting(model, x, u, w, L, continuity):
    from scipy.sparse import csr_matrix

    T, k = u.shape[0], len(model.cols)
    starts, lengths = _segments(T, L)
    M = len(starts)
    nv = k + M * NS
    rows = T + 1 + (M - 1)  # every sample once, and M - 1 continuity defects

    def evaluate(v):
        """(r, J): J sparse (CSR), each 12-row block touching theta, its own segment's
        start and (a defect) the next one's: the solver's trust-region steps by LSMR
        instead of a dense SVD of (T + M) 12 rows by k + 12 M columns"""
        theta, zeta = v[:k], v[k:].reshape(M, NS)
        r = np.zeros((rows, NS))
        blocks = []  # (first row of the 12, first column, (12, width) values)
        row = 0
        for j in range(M):  # the starts, measured
            r[row] = w * (zeta[j] - x[starts[j]])
            blocks.append((row, k + j * NS, np.diag(w)))
            row += 1
        s = zeta.copy()
        phi = np.tile(np.eye(NS), (M, 1, 1))
        psi = np.zeros((M, NS, k))
        idx = np.arange(M)
        for i in range(lengths.max()):  # all segments' step i in one batch call
            active = lengths > i
            ui = u[np.minimum(starts + i, T - 1)]
            s_next, Js, S = model.derivatives(
                theta, s, ui, lambda e, i=i: f"x[{starts[e] + i}] (predicted)", active)
            phi = np.where(active[:, None, None], Js @ phi, phi)
            psi = np.where(active[:, None, None], Js @ psi + S, psi)
            s = np.where(active[:, None], s_next, s)
            for j in idx[active]:
                last = i + 1 == lengths[j]
                if last and j + 1 < M:  # the defect to the next segment's start
                    c = continuity * w
                    r[row] = c * (s[j] - zeta[j + 1])
                    blocks.append((row, k + (j + 1) * NS, -np.diag(c)))
                else:
                    c = w
                    r[row] = c * (s[j] - x[starts[j] + i + 1])
                blocks.append((row, 0, c[:, None] * psi[j]))
                blocks.append((row, k + j * NS, c[:, None] * phi[j]))
                row += 1
        assert row == rows
        ri = np.concatenate([np.repeat(NS * r0 + np.arange(NS), b.shape[1])
                             for r0, _, b in blocks])
        ci = np.concatenate([np.tile(c0 + np.arange(b.shape[1]), NS) for _, c0, b in blocks])
        vals = np.concatenate([b.ravel() for _, _, b in blocks])
        return r.ravel(), csr_matrix((vals, (ri, ci)), shape=(rows * NS, nv))

    return evaluate, M


def _identifiable(J, scale, names, rcond):
    """ValueError naming the free slots the data cannot separate: the right singular vectors
    of J (columns scaled to relative changes of each slot) whose singular value is below
    rcond of the largest"""
    Js = J * scale
    _, sv, vt = np.linalg.svd(Js, full_matrices=False)
    top = sv[0] if sv.size and sv[0] > 0 else 0.0
    weak = [i for i in range(len(sv)) if not sv[i] > rcond * top]
    if not weak:
        return
    parts = []
    for i in weak:
        v = vt[i]
        involved = [j for j in np.argsort(-np.abs(v)) if abs(v[j]) > 0.1]
        combo = " ".join(f"{v[j]:+.2f} {names[j]}" for j in involved)
        rel = abs(sv[i]) / top if top > 0 else 0.0
        parts.append((sorted(names[j] for j in involved), combo, rel))
    slots_named = sorted({n for p in parts for n in p[0]})
    detail = "; ".join(f"the direction {combo} changes the predictions by {rel:.1e} of the "
                       f"best determined one" for _, combo, rel in parts)
    raise ValueError(f"free: the data cannot separate {', '.join(slots_named)} ({detail}): fix "
                     f"some of them (leave them out of free) or record a ride that excites "
                     f"them")


def fit(x, u, *, dt, actuation="pattern2", free, params0=None, substeps=1, weights=None,
        method="one-step", segment=25, continuity=1.0, rcond=RCOND, max_nfev=50,
        tol=1e-12, verbose=0) -> Fit:
    """The free parameter slots that best predict a recorded ride (least squares).

    x (T+1, 12): the recorded 12-states (x0, y0, psi, alpha, gamma, beta, eta, their rates;
    `unicycle.linearize.DIFF_STATES`, `diff_state` of (q, qd)); u (T, nu): the torques held
    over each step (N m, `unicycle.ACTUATORS[actuation]` order); `dt`, `substeps`: the
    recording's control step. `free`: the slots to fit, names of `unicycle.params.FIELDS`
    ("m_b", "I_t[2]", "f_psi"; a triple's name "I_t" is its three slots); the others stay
    at `params0` (a `Params`, the starting point; None: Table 1). `weights` (12,): each
    12-state component's residual multiplier (1 / its noise; None: all 1). `method`: one
    of `METHODS` (module docstring); ``"multiple-shooting"`` uses segments of `segment`
    steps and weighs the continuity defects by `continuity` times `weights`.

    Before fitting, the free columns of the one-step Jacobian at params0 (each scaled by
    its slot's magnitude) are checked: a singular value below `rcond` of the largest means
    the data cannot separate the slots in its singular vector, and a ValueError names
    them. The solver is SciPy's trust-region reflective method, each slot kept in its valid
    range, variables scaled by |params0| (`max_nfev`, `tol` its budget and tolerances)."""
    least_squares = _least_squares()
    x, u, dt, substeps, params0, w, L = _check(x, u, dt, actuation, substeps, params0,
                                               weights, method, segment)
    if not (isinstance(continuity, (int, float)) and math.isfinite(continuity)
            and continuity > 0):
        raise ValueError(f"continuity: expected a finite weight > 0, got {continuity!r}")
    cols = slots(free)
    names = [FIELDS[c] for c in cols]
    base = params0.to_array()
    theta0 = base[cols]
    T, k = u.shape[0], len(cols)
    one = _Model(T, dt, actuation, substeps, base, cols)
    one_step = _one_step(one, x, u, w)
    r0, J0 = one_step(theta0)
    _identifiable(J0, _scale(theta0), names, rcond)

    lo = np.array([0.0 if RULES[FIELDS[c]] != "finite" else -np.inf for c in cols])
    hi = np.full(k, np.inf)
    scale = _scale(theta0)
    if method == "one-step":
        evaluate, v0, M = one_step, theta0, 0
    else:
        evaluate, M = _shooting(_Model(len(_segments(T, L)[0]), dt, actuation, substeps, base,
                                       cols), x, u, w, L, continuity)
        v0 = np.concatenate([theta0, x[_segments(T, L)[0]].ravel()])
        lo = np.concatenate([lo, np.full(M * NS, -np.inf)])
        hi = np.concatenate([hi, np.full(M * NS, np.inf)])
        scale = np.concatenate([scale, np.ones(M * NS)])
    # the strict lower bounds (masses, lengths > 0) as a tenth of a percent of the start
    strict = np.array([RULES[FIELDS[c]] == "> 0" for c in cols])
    lo[:k] = np.where(strict, 1e-3 * np.abs(theta0), lo[:k])
    v0 = np.clip(v0, lo, hi)

    cache = {}

    def both(v):
        key = v.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = evaluate(v)
        return cache[key]

    res = least_squares(lambda v: both(v)[0], v0, jac=lambda v: both(v)[1], bounds=(lo, hi),
                        method="trf", x_scale=scale, ftol=tol, xtol=tol, gtol=tol,
                        max_nfev=max_nfev, verbose=verbose)
    r, J = both(res.x)
    m, nv = r.size, res.x.size
    sigma2 = float(r @ r) / max(m - nv, 1)
    # the covariance in relative units first: columns of very different magnitudes
    JtJ = J.T @ J
    JtJ = (JtJ.toarray() if hasattr(JtJ, "toarray") else JtJ) * np.outer(scale, scale)
    cov_r = np.linalg.pinv(JtJ) * sigma2
    cov = (cov_r * np.outer(scale, scale))[:k, :k]
    theta = res.x[:k]
    params = Params.from_array(one.table(theta))
    return Fit(params=params, free=tuple(names),
               values={n: float(v) for n, v in zip(names, theta)},
               stderr={n: float(math.sqrt(max(cov[i, i], 0.0))) for i, n in enumerate(names)},
               covariance=cov, cost=float(0.5 * r @ r), residual_rms=float(np.sqrt(np.mean(r**2))),
               iterations=int(res.njev or 0), nfev=int(res.nfev), success=bool(res.success),
               message=str(res.message), method=method,
               start_states=None if M == 0 else res.x[k:].reshape(M, NS).copy())
