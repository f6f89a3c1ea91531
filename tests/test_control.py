"""The paper's controllers in C (control.c) against the equations of section 4."""

import math

import numpy as np
import pytest

import unicycle
from unicycle import _core
from unicycle.control import Callback, Linear, Pattern1, Pattern2, pattern1_right, pattern1_windows

P = unicycle.Params()


def mirror_right(psi, rho1, rho2):
    """Eq. (20) written out again in Python: psi1 = psi - 2 pi (int)(psi / 2 pi)."""
    psi1 = psi - 2 * math.pi * math.trunc(psi / (2 * math.pi))
    left = (rho1 <= psi1 < rho2) or (-rho2 <= psi1 < -rho1)
    return not left


def test_rho0_is_pi_over_3_for_table1():
    rho0, rho1, rho2 = pattern1_windows(P)
    assert rho0 == pytest.approx(math.acos(P.e1 / (4 * P.e4)), abs=1e-15)
    assert rho0 == pytest.approx(math.pi / 3, abs=1e-15)
    assert unicycle.Model().rho0 == pytest.approx(math.pi / 3, abs=1e-15)
    assert rho1 == pytest.approx(5 * math.pi / 6) and rho2 == pytest.approx(11 * math.pi / 6)


def test_switching_exactly_at_rho1_rho2():
    _, rho1, rho2 = pattern1_windows(P)
    def below(v):
        return math.nextafter(v, -math.inf)
    # positive crank angles: link 3 on [rho1, rho2), link 1 elsewhere
    assert pattern1_right(below(rho1)) and not pattern1_right(rho1)
    assert not pattern1_right(below(rho2)) and pattern1_right(rho2)
    # negative crank angles (fmod keeps the sign): link 3 on [-rho2, -rho1)
    assert pattern1_right(-rho1) and not pattern1_right(below(-rho1))
    assert not pattern1_right(-rho2) and pattern1_right(below(-rho2))
    # one turn further, the same windows
    assert not pattern1_right(rho1 + 2 * math.pi + 1e-9)
    assert pattern1_right(rho1 + 2 * math.pi - 1e-9)


def test_switching_function_matches_python_mirror():
    _, rho1, rho2 = pattern1_windows(P)
    rng = np.random.default_rng(0)
    for psi in np.concatenate([rng.uniform(-40, 40, 2000), np.linspace(-13, 13, 2601)]):
        assert pattern1_right(psi) == mirror_right(float(psi), rho1, rho2), psi


def test_switching_follows_the_geometry():
    p = P.replace(e2=0.2, e4=0.23)
    rho0 = math.acos((4 * p.e4**2 + p.e1**2 - 4 * p.e2**2) / (4 * p.e1 * p.e4))
    assert unicycle.Model(p).rho0 == pytest.approx(rho0, abs=1e-15)
    r1 = math.pi / 2 + rho0
    assert pattern1_right(r1 - 1e-9, p) and not pattern1_right(r1 + 1e-9, p)


def state(psi=0.3, beta=0.02, gamma=-0.015, psid=2.0, betad=-0.1, gammad=0.05):
    m = unicycle.Model()
    q = m.assemble(psi=psi, beta=beta, gamma=gamma, alpha=0.1)
    return q, m.consistent_velocity(q, psid=psid, gammad=gammad, betad=betad)


@pytest.mark.parametrize("psi", [0.3, 3.0, -3.0, -0.3])
def test_pattern1_torques(psi):
    q, qd = state(psi=psi)
    c = Pattern1(A=7.0, w=0.8, kp1=300.0, ki1=20.0, kp2=160.0, ki2=5.0)
    t = 0.37
    u = c(t, q, qd)
    v = 7.0 * math.sin(2 * math.pi * 0.8 * t) + 300.0 * q[5] + 20.0 * qd[5]
    eta = qd[2] * (160.0 * q[4] + 5.0 * qd[4])
    right = mirror_right(psi, *pattern1_windows()[1:])
    expect = [v, 0.0, eta] if right else [0.0, v, eta]
    np.testing.assert_allclose(u, expect, rtol=1e-14, atol=1e-14)


def test_pattern2_torques():
    q, qd = state()
    c = Pattern2()
    t = 0.61
    u = c(t, q, qd)
    ankle = -1500.0 * q[5] - 30.0 * qd[5]
    np.testing.assert_allclose(
        u, [10 * math.sin(2 * math.pi * t), ankle, ankle, qd[2] * (1600 * q[4] + 50 * qd[4])],
        rtol=1e-14, atol=1e-14)


def test_linear_torques():
    rng = np.random.default_rng(1)
    K, xref, u0 = rng.normal(size=(6, 22)), rng.normal(size=22), rng.normal(size=6)
    q, qd = state()
    u = Linear(K, xref, u0, "all")(0.0, q, qd)
    np.testing.assert_allclose(u, u0 - K @ (np.concatenate([q, qd]) - xref), rtol=1e-12)


def test_c_defaults_are_the_papers():
    for cls, kind in ((Pattern1, 1), (Pattern2, 2)):
        d = dict(zip(("actuation", "A", "w", "kp1", "ki1", "kp2", "ki2"),
                     _core.default_controller(kind)))
        c = cls()
        assert d["actuation"] == c.actuation_code
        for k in ("A", "w", "kp1", "ki1", "kp2", "ki2"):
            assert d[k] == getattr(c, k)
    assert (Pattern1().kp1, Pattern1().ki1, Pattern2().kp1, Pattern2().ki1) == (3000, 60, 1500, 30)


def test_bad_controllers_raise():
    q, qd = state()
    with pytest.raises(ValueError, match="kp1"):
        Pattern1(kp1=math.nan)
    with pytest.raises(ValueError, match="K"):
        Linear(np.zeros((4, 22)), actuation="all")
    with pytest.raises(ValueError, match="actuation"):
        Linear(np.zeros((6, 22)), actuation="hips")

    class Bogus:
        kind = "bogus"
        actuation_code = 0

    with pytest.raises(ValueError, match="controller.kind"):
        _core.control(P.to_array(), Bogus(), 0.0, q, qd)
    with pytest.raises(ValueError, match="qd"):
        _core.control(P.to_array(), Pattern2(), 0.0, q, qd[:5])
    with pytest.raises(TypeError):
        Callback(3.0)
