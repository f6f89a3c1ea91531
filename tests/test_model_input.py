"""Bad input gets a clear exception naming the argument; nothing crashes."""

import numpy as np
import pytest

import unicycle


@pytest.fixture(scope="module")
def state():
    m = unicycle.Model()
    q = m.assemble(beta=0.01)
    return m, q, np.zeros(11), np.zeros(11)


@pytest.mark.parametrize("which", ["q", "qd", "Q"])
@pytest.mark.parametrize("bad, exc, text", [
    (np.zeros(10), ValueError, r"expected shape \(11,\)"),
    (np.zeros((11, 1)), ValueError, r"expected shape \(11,\)"),
    (np.zeros(11, dtype=complex), TypeError, "real numbers"),
    (np.array(["a"] * 11), TypeError, "real numbers"),
    ("hello", TypeError, "real numbers"),
    (None, TypeError, "real numbers"),
    (np.full(11, np.nan), ValueError, "finite"),
    (np.full(11, np.inf), ValueError, "finite"),
])
def test_step_and_accelerations_reject(state, which, bad, exc, text):
    m, q, qd, Q = state
    args = dict(q=q, qd=qd, Q=Q)
    args[which] = bad
    with pytest.raises(exc, match=f"{which}: .*{text}" if which != "Q" else f"Q: .*{text}"):
        m.step(args["q"], args["qd"], args["Q"], 1e-3)
    with pytest.raises(exc, match=f"{which}: "):
        m.accelerations(args["q"], args["qd"], args["Q"])


def test_accepts_lists_ints_float32_and_strided(state):
    m, q, qd, Q = state
    a = m.step(q, qd, Q, 1e-3)
    b = m.step(list(q), [0] * 11, np.zeros(11, dtype=np.int64), 1e-3)
    strided = np.zeros(22)[::2]
    c = m.step(q.astype(np.float64), strided, Q, 1e-3)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[0], c[0])
    # float32 input is widened, not rejected
    m.step(q.astype(np.float32), qd, Q, 1e-3)


@pytest.mark.parametrize("dt, exc, text", [
    (0.0, ValueError, "dt"), (-1e-3, ValueError, "dt"), (np.nan, ValueError, "dt"),
    (np.inf, ValueError, "dt"), ("x", TypeError, "dt"),
])
def test_step_rejects_bad_dt(state, dt, exc, text):
    m, q, qd, Q = state
    with pytest.raises(exc, match=text):
        m.step(q, qd, Q, dt)


@pytest.mark.parametrize("sub, exc", [(0, ValueError), (-3, ValueError), (1.5, TypeError),
                                      ("2", TypeError)])
def test_step_rejects_bad_substeps(state, sub, exc):
    m, q, qd, Q = state
    with pytest.raises(exc, match="substeps"):
        m.step(q, qd, Q, 1e-3, substeps=sub)


def test_step_argument_errors(state):
    m, q, qd, Q = state
    with pytest.raises(TypeError, match="missing required argument 'Q'"):
        m.step(q, qd)
    with pytest.raises(TypeError, match="unexpected keyword argument 'foo'"):
        m.step(q, qd, Q, 1e-3, foo=1)
    with pytest.raises(TypeError, match="multiple values"):
        m.step(q, qd, Q, 1e-3, q=q)
    m.step(q=q, qd=qd, Q=Q, dt=1e-3, substeps=2)


def test_singular_state_raises_not_crashes():
    m = unicycle.Model()
    q = m.assemble(gamma=np.pi / 2)
    with pytest.raises(FloatingPointError, match="positive definite"):
        m.accelerations(q, np.zeros(11), np.zeros(11))


def test_divergence_raises():
    m = unicycle.Model()
    q = m.assemble()
    Q = np.zeros(11)
    Q[10] = 1e300
    with pytest.raises(FloatingPointError):
        m.step(q, np.zeros(11), Q, 1e-3)


@pytest.mark.parametrize("field, value, exc, text", [
    ("m_w", -1.0, ValueError, "m_w"), ("m_b", 0.0, ValueError, "m_b"),
    ("e2", -0.1, ValueError, "e2"), ("g", np.nan, ValueError, "g"),
    ("I_w", (1, 2), ValueError, "I_w"), ("I_t", (0.1, -0.1, 0.2), ValueError, "I_t"),
    ("I_b", 3.0, TypeError, "I_b"), ("f_psi", -0.1, ValueError, "f_psi"),
    ("m_1", "heavy", TypeError, "m_1"), ("e3", 0.45, ValueError, "cannot close"),
    ("e2", 0.4, ValueError, "cannot close"), ("r_w", np.inf, ValueError, "r_w"),
])
def test_params_validation(field, value, exc, text):
    with pytest.raises(exc, match=text):
        unicycle.Params(**{field: value})


def test_params_roundtrip_and_c_defaults():
    from unicycle import _core
    p = unicycle.Params()
    np.testing.assert_array_equal(p.to_array(), _core.default_params())
    assert unicycle.Params.from_array(p.to_array()) == p


def test_raw_core_rejects_bad_param_arrays():
    from unicycle import _core
    with pytest.raises(ValueError, match="params"):
        _core.Model(np.zeros(37))
    with pytest.raises(ValueError, match=r"params: expected shape \(37,\)"):
        _core.Model(np.zeros(5))
    a = _core.default_params()
    a[7] = 0.5  # e3: loops cannot close
    with pytest.raises(ValueError, match="cannot close"):
        _core.Model(a)


def test_model_rejects_non_params():
    with pytest.raises(TypeError, match="params"):
        unicycle.Model({"m_w": 1})


def test_assemble_rejects_non_finite():
    m = unicycle.Model()
    with pytest.raises(ValueError, match="beta"):
        m.assemble(beta=np.nan)
    with pytest.raises(TypeError):
        m.assemble(psi="a")


def test_pickle_model():
    import pickle
    m = unicycle.Model(unicycle.Params(m_b=4.0))
    m2 = pickle.loads(pickle.dumps(m))
    assert m2.params == m.params
