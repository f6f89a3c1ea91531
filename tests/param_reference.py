"""The parameter derivative of one control step by differences, to hold the exact reverse mode
(and `unicycle.identify`) to: ds+/dp (12 x 37) of the 12-state s+ = (x0, y0, z)+
(`unicycle.linearize.DIFF_STATES`) with respect to each slot of the parameter table
(`unicycle.params.FIELDS`).

Each slot is perturbed in a table of its own, the 22-state assembled again from the same
12-state with those parameters (the knees close differently when a length changes: part of
the derivative), stepped by `Batch.step` (the forward step, nothing of the reverse mode) and
the 12-state selected. Central differences at h and h/2, Richardson-extrapolated
((4 D(h/2) - D(h)) / 3, error O(h^4)); a slot at 0 that may not go negative (I_1[0], I_2[2]
of Table 1) gets one-sided differences, extrapolated to O(h^2). All perturbations of all
states are one batch, one C call."""

from __future__ import annotations

import numpy as np

import unicycle
from unicycle.linearize import diff_state, full_state_diff
from unicycle.params import FIELDS, NPARAM, RULES

#: the relative step (the slot's magnitude times this); a slot at 0 gets ZERO_STEP
REL_STEP = 1e-3
ZERO_STEP = 1e-5


def _steps(base, slots):
    h = np.abs(base[slots]) * REL_STEP
    one_sided = (base[slots] == 0) & np.array([RULES[FIELDS[k]] != "finite" for k in slots])
    return np.where(h == 0, ZERO_STEP, h), one_sided


def param_jacobian(s, u, params=None, dt=0.01, actuation="pattern2", substeps=1, slots=None):
    """ds+/dp: (12, k) for one 12-state s (12,) and torques u (nu,), or (m, 12, k) for
    m of them, k the slots (column indices of the table; None: all 37). `params` a `Params`
    (None: Table 1) or a (37,) table, the same for every state."""
    base = (unicycle.Params() if params is None else params)
    base = base.to_array() if isinstance(base, unicycle.Params) else np.asarray(base, float)
    assert base.shape == (NPARAM,)
    slots = list(range(NPARAM)) if slots is None else list(slots)
    s, u = np.asarray(s, float), np.asarray(u, float)
    one = s.ndim == 1
    s, u = np.atleast_2d(s), np.atleast_2d(u)
    m, k = s.shape[0], len(slots)
    h, one_sided = _steps(base, slots)
    # offsets per slot: central -h, +h, -h/2, +h/2; one-sided 0, h, h/2 and h again (unused)
    frac = np.where(one_sided[:, None], [[0.0, 1.0, 0.5, 1.0]], [[-1.0, 1.0, -0.5, 0.5]])
    table = np.tile(base, (m, k, 4, 1))
    for j, slot in enumerate(slots):
        table[:, j, :, slot] += frac[j] * h[j]
    table = table.reshape(-1, NPARAM)
    n = table.shape[0]
    b = unicycle.Batch(n, params=table, dt=dt, substeps=substeps, actuation=actuation,
                       tilt_limit=(np.inf, np.inf))
    reps = k * 4
    b.reset(None, full_state_diff(b, np.repeat(s, reps, axis=0)))
    b.step(np.repeat(u, reps, axis=0))
    assert (b.status == 0).all(), np.unique(b.status)
    f = diff_state(b.state).reshape(m, k, 4, 12)
    d_h = (f[:, :, 1] - f[:, :, 0]) / (h[None, :, None] * (frac[:, 1] - frac[:, 0])[None, :, None])
    d_h2 = (f[:, :, 3] - f[:, :, 2]) / (h[None, :, None] * (frac[:, 3] - frac[:, 2])[None, :, None])
    central = (4 * d_h2 - d_h) / 3
    # one-sided: D(h) = (f(h) - f(0)) / h, D(h/2) = (f(h/2) - f(0)) / (h/2); 2 D(h/2) - D(h)
    d1 = (f[:, :, 1] - f[:, :, 0]) / h[None, :, None]
    d2 = (f[:, :, 2] - f[:, :, 0]) / (0.5 * h[None, :, None])
    forward = 2 * d2 - d1
    out = np.where(one_sided[None, :, None], forward, central).transpose(0, 2, 1)
    return out[0] if one else out
