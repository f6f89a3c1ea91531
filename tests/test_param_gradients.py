"""Gradients with respect to the 37 parameter slots (docs/gradients.md, "Parameter
gradients"): the reverse mode gp = (ds+/dp)^T g (Batch.step_vjp(wrt_params=True), the
faces' Options.vjp) and the forward Jacobian S = ds+/dp (step_jacobians(wrt_params=True)),
two generated kernels and two code paths, against each other and against
Richardson-extrapolated central differences of the step re-assembled in p from the same
12-state; the same bits batch and single env and on every SIMD path; a failed env alone."""

import json
import zlib

import numpy as np
import pytest
from isa_support import run_per_isa

import unicycle
from unicycle import _diffstep
from unicycle.linearize import full_state_diff
from unicycle.params import FIELDS, NPARAM, Params

TABLE1 = Params().to_array()
# the families the report names; r_t is read by no equation (drawing only)
FAMILIES = {
    "masses": [k for k, f in enumerate(FIELDS) if f.startswith("m_")],
    "inertias": [k for k, f in enumerate(FIELDS) if f.startswith("I_")],
    "frictions": [k for k, f in enumerate(FIELDS) if f.startswith("f_")],
    "e3": [FIELDS.index("e3")],
    "r_w": [FIELDS.index("r_w")],
    "other e": [FIELDS.index(f) for f in ("e1", "e2", "e4", "e5", "e6")],
    "g": [FIELDS.index("g")],
}
UNUSED = [FIELDS.index("r_t")]


def random_params(rng, n):
    """n parameter sets near Table 1: masses, inertias, friction and gravity within 20 %,
    the lengths within 4 % (the loops still close for every crank angle); the two inertias
    Table 1 holds at their bound 0 (I_1[0], I_2[2]) made positive, so that central
    differences can straddle them."""
    p = np.tile(TABLE1, (n, 1))
    lengths = [FIELDS.index(f) for f in ("e1", "e2", "e3", "e4", "e5", "e6", "r_w", "r_t")]
    scale = rng.uniform(0.8, 1.2, (n, NPARAM))
    scale[:, lengths] = rng.uniform(0.96, 1.04, (n, len(lengths)))
    p *= scale
    p[:, FIELDS.index("I_1[0]")] = rng.uniform(1e-3, 5e-3, n)
    p[:, FIELDS.index("I_2[2]")] = rng.uniform(1e-3, 5e-3, n)
    for row in p:
        Params.from_array(row)          # validated
    return p


def random_states(rng, n, wild=False):
    s = np.zeros((n, 12))
    s[:, :2] = rng.normal(0, 3, (n, 2))
    s[:, 2:] = rng.normal(0, 1, (n, 10)) * [1.0, 0.5, 0.1, 0.1, 1, 3, 1, 0.5, 0.5, 3]
    s[:, 2] = rng.uniform(-np.pi, np.pi, n)
    if wild:
        s[:, 4] = rng.uniform(-1.0, 1.0, n)
        s[:, 5] = rng.uniform(-0.8, 0.8, n)
        s[:, 7] = rng.uniform(-40, 40, n)
    return s


def analytic(s, u, p, dt, actuation, substeps, g=None):
    """(S (n, 12, 37), gp (n, 37) or None, status) at the 12-states s, env i in p[i]."""
    n = len(s)
    b = unicycle.Batch(n, dt=dt, substeps=substeps, actuation=actuation, params=p,
                       tilt_limit=(np.inf, np.inf))
    b.reset(None, full_state_diff(b, s))
    _, _, S, st = b.step_jacobians(u, wrt_params=True)
    gp = None if g is None else _diffstep.vjp(s, u, g, dt, actuation, substeps, p,
                                              wrt_params=True)[2]
    return S, gp, st


def richardson(s, u, p, dt, actuation, substeps, rel=2e-3):
    """ds+/dp (n, 12, 37) by central differences of the step from the same 12-states
    (the start state assembled again in the perturbed parameters), h = rel * |p_k| and
    h / 2, Richardson-extrapolated (truncation O(h^4)); all envs and slots one C call."""
    n = len(s)
    h = rel * np.abs(p)                                      # (n, 37)
    rows_p, rows_s, rows_u = [], [], []
    for frac in (1.0, -1.0, 0.5, -0.5):
        for k in range(NPARAM):
            pk = p.copy()
            pk[:, k] += frac * h[:, k]
            rows_p.append(pk)
            rows_s.append(s)
            rows_u.append(u)
    P = np.concatenate(rows_p)
    out, st = _diffstep.step(np.concatenate(rows_s), np.concatenate(rows_u), dt, actuation,
                             substeps, P)
    assert np.all(st == 0), np.bincount(st)
    f = out.reshape(4, NPARAM, n, 12)
    d1 = (f[0] - f[1]) / (2 * h.T[:, :, None])
    d2 = (f[2] - f[3]) / h.T[:, :, None]
    return np.transpose((4 * d2 - d1) / 3, (1, 2, 0)), h  # (n, 12, 37)


CASES = [("pattern2", 0.01, 1, False), ("pattern2", 0.01, 3, True), ("pattern1", 0.005, 2, True),
         ("all", 0.01, 1, True), ("pattern2", 0.002, 1, False), ("pattern2", 0.02, 5, False)]


@pytest.mark.parametrize("actuation, dt, substeps, wild", CASES)
def test_param_jacobian_and_vjp_match_richardson_differences(actuation, dt, substeps, wild):
    """S and gp against Richardson-extrapolated central differences, per family of slots:
    the error of each slot's column times the slot's size (a relative change of the
    parameter), over the largest such column of the env, <= 1e-8."""
    rng = np.random.default_rng(zlib.crc32(f"{actuation}{dt}{substeps}{wild}".encode()))
    n = 6
    s, p = random_states(rng, n, wild), random_params(rng, n)
    u = rng.normal(0, 2, (n, len(unicycle.ACTUATORS[actuation])))
    g = rng.normal(0, 1, (n, 12))
    S, gp, st = analytic(s, u, p, dt, actuation, substeps, g)
    assert np.all(st == 0)
    R, _ = richardson(s, u, p, dt, actuation, substeps)
    size = np.abs(p)[:, None, :]
    scale = np.max(np.abs(R * size), axis=(1, 2))           # (n,)
    report = {}
    for name, cols in FAMILIES.items():
        err = np.max(np.abs((S - R) * size)[:, :, cols], axis=(1, 2)) / scale
        report[name] = err.max()
        gerr = np.max(np.abs((gp - np.einsum("nik,ni->nk", R, g)) * np.abs(p))[:, cols],
                      axis=1) / np.max(np.abs(np.einsum("nik,ni->nk", R, g) * np.abs(p)), axis=1)
        report[name + " (gp)"] = gerr.max()
    print(actuation, dt, substeps, wild, {k: f"{v:.1e}" for k, v in report.items()})
    assert max(report.values()) <= 1e-8, report


@pytest.mark.parametrize("actuation, substeps", [("pattern2", 1), ("pattern1", 2), ("all", 3),
                                                 ("pattern2", 40)])
def test_gp_is_the_transposed_param_jacobian(actuation, substeps):
    """gp = S^T g to 1e-12 relative (max-norm per env) over 200 random states with large
    tilt and wheel speed, each env its own parameters; the slot no equation reads (r_t)
    gets exact zeros in both; gs, gu and x_next keep the bits of the state's VJP."""
    rng = np.random.default_rng(zlib.crc32(f"{actuation}{substeps}".encode()))
    n = 48 if substeps == 40 else 200
    s, p = random_states(rng, n, wild=True), random_params(rng, n)
    u = rng.normal(0, 2, (n, len(unicycle.ACTUATORS[actuation])))
    g = rng.normal(0, 1, (n, 12))
    b = unicycle.Batch(n, dt=0.01, substeps=substeps, actuation=actuation, params=p,
                       tilt_limit=(np.inf, np.inf))
    b.reset(None, full_state_diff(b, s))
    _, _, S, st = b.step_jacobians(u, wrt_params=True)
    gs, gu, gp, xn, sv = b.step_vjp(u, g, full=True, wrt_params=True)
    gs0, gu0, xn0, sv0 = b.step_vjp(u, g, full=True)
    ok = st == 0
    assert ok.sum() >= 0.9 * n and np.array_equal(st, sv) and np.array_equal(sv, sv0)
    want = np.einsum("nik,ni->nk", S, g)[ok]
    rel = np.max(np.abs(gp[ok] - want), axis=1) / np.max(np.abs(want), axis=1)
    print(f"{actuation} substeps={substeps}: max rel {rel.max():.2e}")
    assert rel.max() <= 1e-12
    assert np.all(gp[:, UNUSED] == 0) and np.all(S[:, :, UNUSED] == 0)
    assert np.all(np.abs(gp[ok][:, [k for k in range(NPARAM) if k not in UNUSED]]) > 0)
    for a, c in ((gs, gs0), (gu, gu0), (xn[ok], xn0[ok])):
        assert a.tobytes() == c.tobytes()


def test_single_env_batch_and_faces_give_the_same_bits():
    """Model.step_vjp / step_jacobians(wrt_params=True) env by env, Batch.step_vjp and the
    faces' Options.vjp (the diff-VJP binding) give the same bits, per-env parameters."""
    rng = np.random.default_rng(3)
    n = 9
    s, p = random_states(rng, n, wild=True), random_params(rng, n)
    u = rng.normal(0, 2, (n, 4))
    g = rng.normal(0, 1, (n, 12))
    b = unicycle.Batch(n, dt=0.01, substeps=2, params=p, tilt_limit=(np.inf, np.inf))
    b.reset(None, full_state_diff(b, s))
    gs, gu, gp, st = b.step_vjp(u, g, wrt_params=True)
    A, B, P, S, xn, stj = b.step_jacobians(u, full=True, wrt_params=True)
    assert np.all(st == 0) and np.all(stj == 0)
    fs, fu, fp = _diffstep.options(0.01, "pattern2", 2, p).vjp(s, u, g, wrt_params=True)
    assert fp.tobytes() == gp.tobytes() and fs.tobytes() == gs.tobytes()
    assert len(_diffstep.options(0.01, "pattern2", 2, p).vjp(s, u, g)) == 2
    for i in range(n):
        m = unicycle.Model(Params.from_array(p[i]))
        x = b.state[i]
        gsi, gui, gpi, xi = m.step_vjp(x[:11], x[11:], u[i], g[i], 0.01, substeps=2,
                                       wrt_params=True)
        assert gpi.shape == (NPARAM,) and gpi.tobytes() == gp[i].tobytes()
        assert gsi.tobytes() == gs[i].tobytes() and xi.tobytes() == xn[i].tobytes()
        Ai, Bi, Si = m.step_jacobians(x[:11], x[11:], u[i], 0.01, substeps=2, wrt_params=True)
        assert Si.shape == (12, NPARAM) and Si.tobytes() == S[i].tobytes()
        Ai, Bi, Pi, Si, qn, qdn = m.step_jacobians(x[:11], x[11:], u[i], 0.01, substeps=2,
                                                   full=True, wrt_params=True)
        assert Si.tobytes() == S[i].tobytes() and Pi.tobytes() == P[i].tobytes()
    # without the flag: the old tuples
    assert len(b.step_vjp(u, g)) == 3 and len(b.step_jacobians(u)) == 3
    x = b.state[0]
    assert len(unicycle.Model(Params.from_array(p[0])).step_vjp(x[:11], x[11:], u[0], g[0],
                                                                0.01)) == 3


def test_a_failed_env_leaves_its_neighbours_alone():
    """A NaN state, a non-finite cotangent and solve-breaking torques, each in its env:
    that env's gp row is zero (NaN for the non-finite cotangent), as its gs row; the
    other envs' rows are those of a clean run, bit for bit."""
    rng = np.random.default_rng(8)
    n = 13
    s, p = random_states(rng, n), random_params(rng, n)
    u = rng.normal(0, 2, (n, 4))
    g = rng.normal(0, 1, (n, 12))
    opts = _diffstep.options(0.01, "pattern2", 1, p)
    clean = opts.vjp(s, u, g, wrt_params=True)
    s2, g2, u2 = s.copy(), g.copy(), u.copy()
    s2[3, 6] = np.nan
    g2[4, 2] = np.inf
    u2[9] = 1e300
    bad = opts.vjp(s2, u2, g2, wrt_params=True)
    keep = np.ones(n, bool)
    keep[[3, 4, 9]] = False
    for a, c in zip(bad, clean):
        assert a[keep].tobytes() == c[keep].tobytes()
    gp = bad[2]
    assert np.all(gp[[3, 9]] == 0) and np.all(np.isnan(gp[4]))
    assert np.array_equal(gp[[3, 9]] == 0, bad[0][[3, 9]][:, :1].repeat(NPARAM, 1) == 0)


ISA_SCRIPT = r"""
import hashlib, json
import numpy as np
import unicycle
from unicycle import _diffstep
from unicycle.linearize import full_state_diff

def digest(res):
    return hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes() for a in res)).hexdigest()

out = {}
for n, threads, substeps in ((1, 1, 1), (21, 1, 2), (21, 2, 20)):
    rng = np.random.default_rng(11)
    p = np.tile(unicycle.Params().to_array(), (n, 1)) * rng.uniform(0.9, 1.1, (n, 37))
    p[:, 5:13] = unicycle.Params().to_array()[5:13]
    b = unicycle.Batch(n, dt=1e-2, substeps=substeps, threads=threads, params=p)
    f = rng.normal(0, 1, (n, 10)) * [0.8, 0.3, 0.05, 0.05, 1, 2, 1, 0.5, 0.5, 2]
    b.reset(None, b.assemble(None, f))
    u = rng.normal(0, 2, (n, 4))
    g = rng.normal(0, 1, (n, 12))
    if n > 1:
        b.state[5, 14] = np.nan
        g[6, 3] = np.inf
    res = b.step_vjp(u, g, full=True, wrt_params=True)
    jac = b.step_jacobians(u, full=True, wrt_params=True)
    s = np.hstack([rng.normal(0, 1, (n, 2)), f])
    diff = _diffstep.options(1e-2, "pattern2", substeps, p).vjp(s, u, g, wrt_params=True)
    out[f"{n}/{threads}/{substeps}"] = [digest(res), digest(jac[3:4]), digest(diff)]
out["isa"] = unicycle.build_info()["isa"]
print(json.dumps(out))
"""


def test_every_isa_gives_the_scalar_bits():
    """gp (Batch and the diff VJP) and S of 1 and 21 envs, per-env parameters, 1 and 2
    threads, 1, 2 and 20 substeps, a NaN state and a non-finite cotangent among them: one
    set of bits for every SIMD path this machine runs."""
    runs = run_per_isa(ISA_SCRIPT)
    ref = runs.pop("scalar")
    assert ref.pop("isa") == "scalar"
    for isa, res in runs.items():
        assert res.pop("isa") == isa
        assert res == ref, isa
    print(json.dumps(sorted(runs)))
