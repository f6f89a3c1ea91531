"""Property-based tests of unicycle.Batch: constructor parameter sets and step/reset inputs of
any shape, dtype, layout and value. Only TypeError/ValueError (bad input) come out, and the
state never holds a NaN: a diverging env is flagged in `status` instead."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from property_support import FLOATS, NASTY, Tally, examples, real_arrays

from unicycle import Batch

PROP = settings(max_examples=examples(120), deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@pytest.fixture(scope="module")
def tally(request):
    t = Tally()
    yield t
    t.report(request, "test_properties_batch")


ANY = st.one_of(FLOATS, NASTY, st.integers(-3, 300), st.text(max_size=2), st.none(),
                st.booleans(), st.tuples(FLOATS, FLOATS), st.just((1.0, 1.0)))


@given(st.fixed_dictionaries({}, optional={
    "n": st.one_of(st.integers(-2, 8), ANY), "dt": ANY, "substeps": st.one_of(st.integers(-1, 4),
                                                                                ANY),
    "actuation": st.sampled_from(["pattern1", "pattern2", "all", "x", None, 1]),
    "threads": st.one_of(st.none(), st.integers(-1, 3), ANY),
    "solver": st.sampled_from([None, "dense", "klu", "lu", 0]),
    "tilt_limit": st.one_of(st.just((1.0, 1.0)), st.tuples(FLOATS, FLOATS), ANY)}))
@PROP
def test_constructor(tally, kw):
    kw.setdefault("n", 3)
    try:
        b = Batch(**kw)
    except (TypeError, ValueError, OverflowError) as e:
        tally.hit("constructor", type(e).__name__)
        assert str(e), "an exception without a message"
        return
    tally.hit("constructor")
    assert b.state.shape == (b.n, 22) and np.all(np.isfinite(b.state))
    b.step(np.zeros((b.n, b.nu)))
    assert np.all(np.isfinite(b.state))


@given(st.one_of(real_arrays((5, 4)), real_arrays((5, 3)), real_arrays((4,)),
                 real_arrays((5, 4, 1)), st.none(), st.text(max_size=3),
                 st.lists(FLOATS, max_size=6)),
       st.one_of(st.none(), real_arrays((5,)), st.just(np.ones(5, dtype=bool)),
                 st.just(np.zeros(4, dtype=bool)), st.text(max_size=2)))
@PROP
def test_step_inputs(tally, actions, reset_mask):
    b = Batch(5, dt=1e-3, threads=1)
    try:
        b.step(actions, reset_mask=reset_mask)
    except (TypeError, ValueError) as e:
        tally.hit("step", type(e).__name__)
        assert "action" in str(e) or "reset" in str(e) or "controller" in str(e), e
        return
    tally.hit("step", "ok" if (b.status == 0).all() else "flagged")
    assert np.all(np.isfinite(b.state)), "NaN in the batch state"
    assert set(np.unique(b.status)) <= {0, 1, 2, 3, 4}


@given(st.one_of(st.none(), st.integers(-7, 7), st.lists(st.integers(-7, 7), max_size=4),
                 real_arrays((2,)), st.text(max_size=2)),
       st.one_of(st.none(), real_arrays((22,)), real_arrays((2, 22)), real_arrays((1, 22)),
                 real_arrays((3,)), st.text(max_size=2)))
@PROP
def test_reset_inputs(tally, index, state):
    b = Batch(5, dt=1e-3, threads=1)
    try:
        b.reset(index=index, state=state)
    except (TypeError, ValueError, IndexError) as e:
        tally.hit("reset", type(e).__name__)
        assert str(e)
        return
    tally.hit("reset")
    assert np.all(np.isfinite(b.state)), "reset put a non-finite state in"
    b.step(np.zeros((5, 4)))
    assert np.all(np.isfinite(b.state))
