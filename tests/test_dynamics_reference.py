"""The C core against an independent formulation (unicycle/reference.py: Lagrange's
equations from forward kinematics, complex-step and finite-difference Jacobians)."""

import numpy as np
import pytest
from conftest import load_reference, random_state

import unicycle

ref = load_reference()


def ref_params(p: unicycle.Params):
    return {k: getattr(p, k) for k in p.__dataclass_fields__}


@pytest.mark.parametrize("g", [9.81, 0.0, -9.81])
def test_accelerations_match_reference(g, rng):
    """qdd and lam to 1e-9 relative at 200+ random consistent states and forces."""
    params = unicycle.Params(g=g)
    model = unicycle.Model(params)
    p = ref_params(params)
    worst_qdd = worst_lam = 0.0
    n = 70 if g else 65  # 205 states in all
    for _ in range(n):
        q, qd = random_state(model, rng)
        Q = rng.normal(size=11) * 5
        qdd, lam = model.accelerations(q, qd, Q)
        qdd_ref, lam_ref = ref.accelerations(q, qd, Q, p)
        worst_qdd = max(worst_qdd, np.max(np.abs(qdd - qdd_ref)) / np.max(np.abs(qdd_ref)))
        worst_lam = max(worst_lam, np.max(np.abs(lam - lam_ref)) / np.max(np.abs(lam_ref)))
    assert worst_qdd < 1e-9
    assert worst_lam < 1e-9


def test_parts_match_reference(model, rng):
    p = ref_params(model.params)
    for _ in range(20):
        q, qd = random_state(model, rng)
        M = model.mass_matrix(q)
        np.testing.assert_allclose(M, ref.mass_matrix(q, p), rtol=0, atol=1e-12 * np.abs(M).max())
        h_ref = ref.bias_forces(q, qd, p)
        np.testing.assert_allclose(model.bias(q, qd), h_ref, rtol=0,
                                   atol=1e-10 * np.abs(h_ref).max())
        np.testing.assert_allclose(model.constraint_jacobian(q), ref.constraint_jacobian(q, p),
                                   rtol=0, atol=1e-13)
        b_ref = ref.constraint_bias(q, qd, p)
        np.testing.assert_allclose(model.constraint_bias(q, qd), b_ref, rtol=0,
                                   atol=1e-10 * max(1.0, np.abs(b_ref).max()))
        E = model.energy(q, qd)
        assert abs(E - ref.energy(q, qd, p)) < 1e-12 * max(1.0, abs(E))


def test_randomized_parameters_match_reference(rng):
    """Agreement is not an accident of Table 1: scale every parameter at random."""
    base = unicycle.Params()
    for _ in range(10):
        f = lambda: rng.uniform(0.5, 1.5)  # noqa: E731
        params = base.scaled(m_w=f(), m_b=f(), m_1=f(), m_2=f(), m_t=f(), e5=f(), e6=f(),
                             r_w=f(), I_w=f(), I_b=f(), I_1=f(), I_2=f(), I_t=f(), f_psi=f(),
                             f_alpha=f(), f_beta=f(), f_th1=f(), f_eta=f(), g=f())
        model = unicycle.Model(params)
        q, qd = random_state(model, rng)
        Q = rng.normal(size=11)
        qdd, _ = model.accelerations(q, qd, Q)
        qdd_ref, _ = ref.accelerations(q, qd, Q, ref_params(params))
        assert np.max(np.abs(qdd - qdd_ref)) < 1e-9 * np.max(np.abs(qdd_ref))


def test_assembly_matches_reference(model, rng):
    p = ref_params(model.params)
    for _ in range(50):
        kw = dict(psi=rng.uniform(-7, 7), beta=rng.uniform(-1, 1), alpha=rng.uniform(-3, 3),
                  gamma=rng.uniform(-1, 1), eta=rng.uniform(-3, 3))
        q = model.assemble(**kw)
        q_ref = ref.assemble(p, **kw)
        # same branch: thigh/shank angles agree modulo 2 pi
        d = np.angle(np.exp(1j * (q - q_ref)))
        assert np.max(np.abs(d)) < 1e-12
        assert np.max(np.abs(model.loop_residual(q))) < 1e-14
