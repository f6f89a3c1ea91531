"""Property-based tests of the single-unicycle API: Model, Params and the raw _core functions.

Every public function gets arrays of random shape, dtype, byte order and layout (strided,
Fortran, read-only), NaN/inf/huge values and wrong types. The contract (README, docs/api.md):
bad input raises TypeError or ValueError naming the argument; a numerical failure raises
FloatingPointError; nothing else comes out, and what does come out is finite and on the
constraints. Counts of inputs tried are printed at the end of the module.
"""

import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from property_support import (
    FLOATS,
    MODERATE,
    NASTY,
    Tally,
    acceptable,
    anything,
    examples,
    real_arrays,
)

import unicycle
from unicycle import _core
from unicycle.params import FIELDS, NPARAM

SLOW_OK = [HealthCheck.too_slow, HealthCheck.data_too_large]
PROP = settings(max_examples=examples(150), deadline=None, suppress_health_check=SLOW_OK)
FEW = settings(max_examples=examples(40), deadline=None, suppress_health_check=SLOW_OK)
MODEL = unicycle.Model()
DOCUMENTED = (TypeError, ValueError, FloatingPointError)


@pytest.fixture(scope="module")
def tally(request):
    t = Tally()
    yield t
    t.report(request, "test_properties_model")


# name -> (arguments, extra fixed arguments, may fail numerically, output shapes)
VECTOR_FUNCTIONS = {
    "accelerations": (("q", "qd", "Q"), (), True, [(11,), (6,)]),
    "step": (("q", "qd", "Q"), (1e-3,), True, [(11,), (11,)]),
    "energy": (("q", "qd"), (), False, [()]),
    "mass_matrix": (("q",), (), False, [(11, 11)]),
    "bias": (("q", "qd"), (), False, [(11,)]),
    "constraint_jacobian": (("q",), (), False, [(6, 11)]),
    "constraint_bias": (("q", "qd"), (), False, [(6,)]),
    "loop_residual": (("q",), (), False, [(4,)]),
    "complete_velocity": (("q", "qd"), (), True, [(11,)]),
    "project": (("q", "qd"), (), True, [(11,), (11,)]),
    "residuals": (("q", "qd"), (), False, [(4,), (6,)]),
}


def check_outcome(tally, name, call, arg_names, args, may_fail):
    ok = [acceptable(a)[0] for a in args]
    try:
        out = call()
    except (TypeError, ValueError) as e:
        tally.hit(name, type(e).__name__)
        bad = [n for n, good in zip(arg_names, ok) if not good]
        assert bad, f"{name} rejected acceptable input: {e}"
        assert any(f"{n}:" in str(e) for n in bad), f"{name}: message names no argument: {e}"
        return None
    except FloatingPointError as e:
        tally.hit(name, "FloatingPointError")
        assert may_fail, f"{name} raised FloatingPointError: {e}"
        assert all(ok), f"{name}: bad input must be refused before computing: {e}"
        return None
    tally.hit(name, "ok")
    assert all(ok), f"{name} accepted {[a for a, g in zip(args, ok) if not g]!r}"
    return out


@pytest.mark.parametrize("name", sorted(VECTOR_FUNCTIONS))
def test_vector_arguments(tally, name):
    arg_names, extra, may_fail, shapes = VECTOR_FUNCTIONS[name]

    @PROP
    # a third of the draws have every argument of the right shape (any dtype, layout, value)
    @given(st.one_of(st.tuples(*[real_arrays((11,)) for _ in arg_names]),
                     st.tuples(*[anything() for _ in arg_names]),
                     st.tuples(*[anything() for _ in arg_names])))
    def prop(args):
        fn = getattr(MODEL, name)
        before = [np.array(a, copy=True) if isinstance(a, np.ndarray) else None for a in args]
        with warnings.catch_warnings():
            warnings.simplefilter("error", np.exceptions.ComplexWarning)
            # arbitrary states are far off the loops: project() says so, by design
            warnings.simplefilter("ignore", unicycle.model.ProjectionWarning)
            out = check_outcome(tally, name, lambda: fn(*args, *extra), arg_names, args,
                                may_fail)
        for a, b in zip(args, before):  # inputs are never written
            if b is not None:
                np.testing.assert_array_equal(a, b)
        if out is None:
            return
        outs = out if isinstance(out, tuple) else (out,)
        assert [np.shape(o) for o in outs] == shapes
        for o in outs:
            assert np.asarray(o).dtype == np.float64
        # the solving functions check their results; the pure evaluations are finite
        # for states below 1e100 (beyond, an angle sum like psi + th2 can overflow)
        size = max(np.max(np.abs(acceptable(a)[1])) for a in args)
        if may_fail or size <= 1e100:
            for o in outs:
                assert np.all(np.isfinite(o)), f"{name} returned non-finite {o}"

    prop()
    assert tally.counts[name] >= examples(100)


def assembled_states():
    """A consistent state: any crank and pitch angle, moderate tilt and rates."""
    return st.builds(
        lambda psi, beta, alpha, gamma, eta, rates: (
            MODEL.assemble(psi=psi, beta=beta, alpha=alpha, gamma=gamma, eta=eta),
            rates),
        st.floats(-50, 50), st.floats(-1.2, 1.2), st.floats(-50, 50), st.floats(-1.2, 1.2),
        st.floats(-50, 50), st.lists(st.floats(-20, 20), min_size=5, max_size=5))


@given(assembled_states(), st.lists(st.floats(-100, 100), min_size=11, max_size=11),
       st.floats(1e-5, 2e-2), st.integers(1, 4))
@PROP
def test_step_stays_on_constraints_or_raises(tally, state, Q, dt, substeps):
    q, rates = state
    qd = MODEL.consistent_velocity(q, *rates)
    try:
        q1, qd1 = MODEL.step(q, qd, Q, dt, substeps)
    except FloatingPointError:
        tally.hit("step_on_constraints", "FloatingPointError")
        return
    tally.hit("step_on_constraints")
    assert np.all(np.isfinite(q1)) and np.all(np.isfinite(qd1))
    c, v = MODEL.residuals(q1, qd1)
    assert np.max(np.abs(c)) <= 1e-12
    assert np.max(np.abs(v)) <= 1e-10 * (1 + np.max(np.abs(qd1)))
    # deterministic to the bit
    q2, qd2 = MODEL.step(q, qd, Q, dt, substeps)
    assert q1.tobytes() == q2.tobytes() and qd1.tobytes() == qd2.tobytes()


@given(st.lists(st.floats(-100, 100), min_size=11, max_size=11).map(np.array),
       st.floats(-1.3, 1.3), st.lists(MODERATE, min_size=11, max_size=11).map(np.array),
       st.lists(st.floats(-1e3, 1e3), min_size=11, max_size=11).map(np.array))
@PROP
def test_accelerations_solve_the_kkt_system(tally, q, gamma, qd, Q):
    """Off the constraint manifold too: any q with |gamma| < 1.3 (M well enough conditioned)."""
    q[4] = gamma
    qdd, lam = MODEL.accelerations(q, qd, Q)
    tally.hit("accelerations_kkt")
    M, h = MODEL.mass_matrix(q), MODEL.bias(q, qd)
    A, b = MODEL.constraint_jacobian(q), MODEL.constraint_bias(q, qd)
    scale = 1 + np.max(np.abs(Q)) + np.max(np.abs(h)) + np.max(np.abs(A.T @ lam))
    np.testing.assert_allclose(M @ qdd + h - Q - A.T @ lam, 0, atol=1e-9 * scale)
    np.testing.assert_allclose(A @ qdd + b, 0, atol=1e-9 * (1 + np.max(np.abs(b))
                                                           + np.max(np.abs(qdd))))


PARAM_VALUES = st.one_of(MODERATE, st.floats(-1, 3), FLOATS, NASTY)


@st.composite
def param_arrays(draw):
    """Table 1 with a few slots replaced, by a factor or by anything."""
    a = _core.default_params()
    for i in draw(st.lists(st.integers(0, NPARAM - 1), max_size=5)):
        if draw(st.booleans()):
            a[i] *= draw(st.floats(0.5, 1.5))
        else:
            a[i] = draw(PARAM_VALUES)
    return a


@given(param_arrays())
@settings(max_examples=examples(300), deadline=None)
def test_params_python_and_c_validation_agree(tally, a):
    """The C core refuses a parameter array exactly when Params does."""
    try:
        _core.Model(a)
        c_ok = True
    except ValueError as e:
        assert "params" in str(e)
        c_ok = False
    try:
        p = unicycle.Params.from_array(a)
        py_ok = True
    except ValueError as e:
        assert any(n.split("[")[0] in str(e) for n in FIELDS) or "cannot close" in str(e), e
        py_ok = False
    tally.hit("params_python_vs_c", "ok" if c_ok else "refused")
    assert c_ok == py_ok, f"C {'accepts' if c_ok else 'refuses'} but Params does not: {a}"
    if py_ok:
        np.testing.assert_array_equal(p.to_array(), a)


SCALAR_FIELDS = [f for f in FIELDS if "[" not in f]
TRIPLE_FIELDS = sorted({f.split("[")[0] for f in FIELDS if "[" in f})


@given(st.sampled_from(SCALAR_FIELDS + TRIPLE_FIELDS),
       st.one_of(PARAM_VALUES, st.text(max_size=3), st.none(), st.booleans(),
                 st.lists(PARAM_VALUES, max_size=4), st.tuples(PARAM_VALUES, PARAM_VALUES,
                                                                PARAM_VALUES),
                 st.integers(-5, 5), st.just(np.float32(0.3)), st.just(np.int64(2))))
@PROP
def test_params_fields_raise_naming_the_field(tally, field, value):
    try:
        p = unicycle.Params(**{field: value})
    except (TypeError, ValueError) as e:
        tally.hit("params_fields", type(e).__name__)
        assert field in str(e) or "cannot close" in str(e), e
        return
    tally.hit("params_fields")
    # whatever Params accepts makes a working model
    m = unicycle.Model(p)
    q = m.assemble(beta=0.1, psi=1.0)
    assert np.max(np.abs(m.loop_residual(q))) < 1e-12


@given(param_arrays().filter(lambda a: _params_ok(a)), st.floats(-6, 6), st.floats(-1, 1))
@FEW
def test_any_valid_params_assemble_and_step(tally, a, psi, beta):
    p = unicycle.Params.from_array(a)
    m = unicycle.Model(p)
    q = m.assemble(psi=psi, beta=beta, gamma=0.05)
    qd = m.consistent_velocity(q, 1.0, 0.1, 0.1, 0.2, 0.3)
    try:
        q1, _ = m.step(q, qd, np.zeros(11), 1e-3)
    except FloatingPointError:
        tally.hit("valid_params_step", "FloatingPointError")
        return
    tally.hit("valid_params_step")
    assert np.max(np.abs(m.loop_residual(q1))) <= 1e-12


def _params_ok(a):
    try:
        unicycle.Params.from_array(a)
        return True
    except ValueError:
        return False


ASSEMBLE_ARGS = ("psi", "beta", "alpha", "gamma", "eta", "x0", "y0")


@given(st.dictionaries(st.sampled_from(ASSEMBLE_ARGS),
                       st.one_of(MODERATE, FLOATS, NASTY, st.integers(-10**30, 10**30),
                                 st.text(max_size=2), st.none())))
@PROP
def test_assemble(tally, kw):
    try:
        q = MODEL.assemble(**kw)
    except (TypeError, ValueError, OverflowError) as e:
        tally.hit("assemble", type(e).__name__)
        # refused: what is not a finite number, and a tilt past pi/2 (the wheel below
        # the ground)
        bad = [k for k, v in kw.items()
               if not isinstance(v, (int, float)) or not math.isfinite(float(v))
               or (k in ("beta", "gamma") and abs(v) > math.pi / 2)]
        assert bad, f"assemble refused {kw}: {e}"
        return
    tally.hit("assemble")
    assert np.all(np.isfinite(q))
    if abs(kw.get("psi", 0)) < 1e3 and abs(kw.get("beta", 0)) < 1e3:
        assert np.max(np.abs(MODEL.loop_residual(q))) < 1e-12


@given(st.sampled_from(["pattern1", "pattern2", "all", "ALL", "", None, 3, 1.5]),
       anything(6))
@PROP
def test_actuate(tally, actuation, u):
    n = {"pattern1": 3, "pattern2": 4, "all": 6}.get(actuation if isinstance(actuation, str)
                                                      else None)
    try:
        Q = MODEL.actuate(u, actuation)
    except (TypeError, ValueError) as e:
        tally.hit("actuate", type(e).__name__)
        assert n is None or not acceptable(u, n)[0], e
        assert ("actuation" in str(e)) if n is None else ("u:" in str(e)), e
        return
    tally.hit("actuate")
    ok, uf = acceptable(u, n)
    assert ok
    want = np.zeros(11)
    if actuation == "pattern1":
        want[[6, 8, 10]] = uf
    else:
        want[2], want[5] = uf[0], -uf[0]
        want[[7, 9, 10] if n == 4 else [6, 7, 8, 9, 10]] = uf[1:]
    np.testing.assert_array_equal(Q, want)


@given(st.sampled_from(["dt", "substeps"]),
       st.one_of(FLOATS, NASTY, st.integers(-10, 10**7), st.text(max_size=2), st.none()))
@PROP
def test_step_scalars(tally, which, value):
    q = MODEL.assemble(beta=0.01)
    kw = {"dt": 1e-4, "substeps": 1}
    kw[which] = value
    try:
        MODEL.step(q, np.zeros(11), np.zeros(11), **kw)
    except (TypeError, ValueError, FloatingPointError) as e:
        tally.hit("step_scalars", type(e).__name__)
        if not isinstance(e, FloatingPointError):
            assert which in str(e), e
        return
    tally.hit("step_scalars")
    if which == "dt":
        assert isinstance(value, (int, float)) and math.isfinite(value) and value > 0
    else:
        assert isinstance(value, int) and 1 <= value <= 1_000_000


@given(real_arrays((11,)), real_arrays((11,)))
@FEW
def test_raw_core_model_with_any_real_arrays(tally, q, qd):
    """The exact-dtype fast path (float64, C-contiguous) and the converting path agree."""
    ok_q, fq = acceptable(q)
    ok_qd, fqd = acceptable(qd)
    assume(ok_q and ok_qd and np.max(np.abs(fqd)) < 1e100)
    tally.hit("fast_and_slow_paths")
    np.testing.assert_array_equal(MODEL.bias(q, qd), MODEL.bias(fq, fqd))
    np.testing.assert_array_equal(MODEL.mass_matrix(q), MODEL.mass_matrix(fq))


FLOORS = {k: examples(v) for k, v in {
    "accelerations_kkt": 100, "step_on_constraints": 100, "params_python_vs_c": 200,
    "params_fields": 100, "valid_params_step": 30, "assemble": 100, "actuate": 100,
    "step_scalars": 100, "fast_and_slow_paths": 20}.items()}


def test_every_property_ran_its_inputs(tally):
    """Runs last in this module: each property above ran at least its floor of inputs."""
    ran = {k: v for k, v in tally.counts.items() if k in FLOORS}
    if len(ran) < len(FLOORS):
        pytest.skip("only part of the module was selected")
    short = {k: (v, FLOORS[k]) for k, v in ran.items() if v < FLOORS[k]}
    assert not short, f"properties that ran fewer inputs than their floor: {short}"
