"""unicycle.identify.fit: the parameters of a recorded ride (docs/identification.md).

The ride is the paper's PATTERN 2 controller for 5 s at dt = 5 ms, simulated with four
parameters perturbed (body mass, turntable spin inertia, wheel and turntable friction), its
12-states given gaussian noise of 1e-5; fit starts from Table 1."""

import sys

import numpy as np
import pytest
from conftest import ROOT

pytest.importorskip("scipy")
import unicycle  # noqa: E402
import unicycle.identify as ident  # noqa: E402
from unicycle.linearize import diff_state  # noqa: E402
from unicycle.params import FIELDS  # noqa: E402

sys.path.insert(0, str(ROOT / "tests"))
from param_reference import param_jacobian  # noqa: E402

DT, NOISE = 0.005, 1e-5
FREE = ["m_b", "I_t[2]", "f_psi", "f_eta"]
TRUE = unicycle.Params().replace(m_b=3.5 * 1.05, I_t=(0.108, 0.108, 0.216 * 0.95),
                                 f_psi=0.25 * 1.08, f_eta=0.2 * 0.93)


def ride(params=TRUE, t_final=5.0, noise=NOISE, seed=0):
    traj = unicycle.simulate(unicycle.Pattern2(), t_final=t_final, dt=DT, params=params)
    assert traj.upright
    x = diff_state(np.concatenate([traj.q, traj.qd], axis=1))
    return x + np.random.default_rng(seed).normal(0, noise, x.shape), traj.u


@pytest.fixture(scope="module")
def data():
    return ride()


def errors(res):
    t = TRUE.to_array()
    return {k: (res.values[k] - t[FIELDS.index(k)]) / t[FIELDS.index(k)] for k in res.free}


@pytest.mark.parametrize("method", ident.METHODS)
def test_fit_recovers_four_parameters_of_a_noisy_pattern2_ride(data, method):
    x, u = data
    res = ident.fit(x, u, dt=DT, actuation="pattern2", free=FREE, params0=unicycle.Params(),
                    method=method)
    err = errors(res)
    t = TRUE.to_array()
    assert res.success, res.message
    for k in FREE:
        assert abs(err[k]) < 0.02, (k, err[k])
        # the error is what the noise explains: within 5 standard errors (and those small)
        assert abs(res.values[k] - t[FIELDS.index(k)]) < 5 * res.stderr[k] + 1e-9, (k, res)
        assert res.stderr[k] < 1e-3 * t[FIELDS.index(k)]
    assert set(res.stderr) == set(FREE) and res.iterations >= 1 and res.cost > 0
    # the fitted parameters are the defaults except the free slots
    p, d = res.params.to_array(), unicycle.Params().to_array()
    others = [j for j, f in enumerate(FIELDS) if f not in FREE]
    assert np.array_equal(p[others], d[others])
    # the residual is the noise's: one-step residuals mix two samples' noise
    assert NOISE * 0.5 < res.residual_rms < NOISE * 3
    # the cost as work, not seconds (a loaded or sanitized machine's seconds say nothing):
    # exact Jacobians converge in few iterations (measured: 4 one-step, 16 multiple shooting)
    assert res.iterations <= (8 if method == "one-step" else 30), res.iterations
    if method == "multiple-shooting":
        assert res.start_states.shape == (-(-len(u) // 25), 12)
    print(f"{method}: {res}, relative errors "
          + ", ".join(f"{k} {v:+.1e}" for k, v in err.items()))


def test_fit_on_the_oracles_differences_finds_the_same_parameters(data, monkeypatch):
    """the fit's logic on a derivative that is not the core's: ds+/dp by Richardson
    differences of the forward step (tests/param_reference.py), the state Jacobians the
    core's forward mode"""
    cols = ident.slots(FREE)

    def differences(batch, u):
        A, B, P, xn, st = batch.step_jacobians(u, full=True)
        S = np.zeros((batch.n, 12, 37))
        S[:, :, cols] = param_jacobian(diff_state(batch.state), u, batch.params_of(0), batch.dt,
                                       batch.actuation, batch.substeps, slots=cols)
        return A, B, P, S, xn, st

    x, u = data
    exact = ident.fit(x, u, dt=DT, free=FREE)
    monkeypatch.setattr(ident, "_jacobians", differences)
    by_differences = ident.fit(x, u, dt=DT, free=FREE)
    for k in FREE:
        assert abs(by_differences.values[k] - exact.values[k]) < 1e-3 * exact.stderr[k] + 1e-12
        assert abs(by_differences.stderr[k] / exact.stderr[k] - 1) < 1e-4


def test_unidentifiable_slots_are_named(data):
    x, u = data
    # the turntable's radius enters no equation (its inertia is given): no data separates it
    with pytest.raises(ValueError, match=r"free: the data cannot separate r_t \("):
        ident.fit(x, u, dt=DT, free=["m_b", "r_t"])
    # a ride at rest, balanced by nothing moving: the frictions have no rate to act on
    z0, u0 = unicycle.linearize.equilibrium(unicycle.Model(), "pattern2")
    z = np.zeros((41, 12))
    z[:, 2:] = z0
    with pytest.raises(ValueError, match=r"cannot separate f_alpha, f_eta"):
        ident.fit(z, np.tile(u0, (40, 1)), dt=DT, free=["m_b", "f_alpha", "f_eta"])


def test_bad_inputs_are_refused_by_name(data):
    x, u = data
    with pytest.raises(ValueError, match=r"x: expected shape \(T\+1, 12\)"):
        ident.fit(x[:, :11], u, dt=DT, free=FREE)
    with pytest.raises(ValueError, match=r"u: expected shape \(1000, 4\)"):
        ident.fit(x, u[:-1], dt=DT, free=FREE)
    with pytest.raises(ValueError, match=r"u: expected shape \(1000, 3\)"):
        ident.fit(x, u, dt=DT, free=FREE, actuation="pattern1")
    bad = x.copy()
    bad[7, 3] = np.nan
    with pytest.raises(ValueError, match=r"x: row 7 is not finite"):
        ident.fit(bad, u, dt=DT, free=FREE)
    with pytest.raises(ValueError, match=r"free: unknown slot 'm_x'; the slots are m_w, m_b"):
        ident.fit(x, u, dt=DT, free=["m_b", "m_x"])
    with pytest.raises(ValueError, match=r"free: I_t\[2\] named twice"):
        ident.fit(x, u, dt=DT, free=["I_t", "I_t[2]"])
    with pytest.raises(ValueError, match="free: expected at least one slot name"):
        ident.fit(x, u, dt=DT, free=[])
    with pytest.raises(TypeError, match="free: expected slot names"):
        ident.fit(x, u, dt=DT, free=[3])
    with pytest.raises(ValueError, match="method: expected one of"):
        ident.fit(x, u, dt=DT, free=FREE, method="single-shooting")
    with pytest.raises(ValueError, match="weights: expected 12 finite values > 0"):
        ident.fit(x, u, dt=DT, free=FREE, weights=np.zeros(12))
    with pytest.raises(TypeError, match="params0: expected a unicycle.Params"):
        ident.fit(x, u, dt=DT, free=FREE, params0=unicycle.Params().to_array())
    with pytest.raises(ValueError, match="dt: expected a finite time step > 0"):
        ident.fit(x, u, dt=-1.0, free=FREE)
    with pytest.raises(ValueError, match="actuation: expected one of"):
        ident.fit(x, u, dt=DT, free=FREE, actuation="pattern3")
    with pytest.raises(ValueError, match="segment: expected an int >= 1"):
        ident.fit(x, u, dt=DT, free=FREE, method="multiple-shooting", segment=0)
    assert ident.slots("I_t") == [25, 26, 27] and ident.slots(["m_b", "g"]) == [1, 36]
