"""Property-based tests of the env step (the C task kernel, `_core.Task`): actions and noise
of any shape, dtype, layout and value. A refused input raises ValueError or TypeError naming
the argument and changes nothing; an accepted one is applied clipped to the limits, and the
observation stays inside its Box."""

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from property_support import FLOATS, MODERATE, Tally, anything, examples, layouts, real_arrays

from unicycle.envs import EnvBatch

PROP = settings(max_examples=examples(150), deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
NU = 4  # pattern2


def well_formed(shape):
    """Finite float64 arrays of the expected shape in any layout: what the step must accept.
    Drawn as often as the near misses, so the floors of test_enough_inputs_were_tried hold
    with room to spare (the near-miss strategies alone accept about 1 input in 10, and a
    floor of 10 accepted out of 150 then fails a few runs in a hundred)."""
    return hnp.arrays(np.float64, shape, elements=MODERATE).flatmap(layouts)


@pytest.fixture(scope="module")
def tally(request):
    t = Tally()
    yield t
    t.report(request, "test_properties_env")


def expected_torques(x, shape, limit):
    """The oracle: float64 torques when the step must accept x, else None. Real numbers are
    any bool, int or float dtype (as the envs document), of exactly `shape`, all finite."""
    if isinstance(x, (str, bytes, dict)) or x is None:
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            a = np.asarray(x)
            if a.dtype.kind not in "biuf" or a.shape != shape:
                return None
            f = a.astype(np.float64)
    except (TypeError, ValueError, OverflowError):
        return None
    if not np.all(np.isfinite(f)):
        return None
    return np.minimum(np.maximum(f, -limit), limit)


def fresh(n):
    sim = EnvBatch(n, threads=1)
    sim.reset_all()
    return sim


def check_result(sim, obs, x_before):
    assert obs.dtype == np.float32 and np.all(np.isfinite(obs))
    assert np.all(np.abs(obs) <= sim.obs_high)
    assert np.all(np.isfinite(sim.batch.state))
    assert not np.array_equal(sim.batch.state, x_before)


@given(st.one_of(well_formed((NU,)), st.one_of(anything(NU), real_arrays((NU,)),
                                                real_arrays((1, NU)))))
@PROP
def test_single_env_actions(tally, action):
    sim = fresh(1)
    x0, steps0 = sim.batch.state.copy(), sim.steps.copy()
    u = expected_torques(action, (NU,), sim.torque_limit)
    try:
        obs, reward, term, trunc, info = sim.step_single_env(action)
    except ValueError as e:
        tally.hit("step_single_env", "ValueError")
        assert u is None, f"refused an acceptable action: {e}"
        assert str(e).startswith("action:"), e
        assert np.array_equal(sim.batch.state, x0) and np.array_equal(sim.steps, steps0)
        return
    tally.hit("step_single_env")
    assert u is not None, f"accepted {action!r}"
    assert np.array_equal(sim.task_kernel.torques[0], u)
    check_result(sim, obs, x0)
    assert isinstance(reward, float) and reward <= 1.0
    assert isinstance(term, bool) and isinstance(trunc, bool) and set(info) == {"status", "time"}


@given(st.one_of(well_formed((3, NU)),
                 st.one_of(real_arrays((3, NU)), real_arrays((NU,)), real_arrays((3, NU + 1)),
                           st.lists(st.lists(FLOATS, min_size=NU, max_size=NU), min_size=3,
                                    max_size=3),
                           anything(NU))),
       st.one_of(st.none(), well_formed((3, 10)),
                 st.one_of(real_arrays((3, 10)), real_arrays((3, 9)), st.text(max_size=2))))
@PROP
def test_vector_actions_and_noise(tally, actions, noise):
    sim = fresh(3)
    x0 = sim.batch.state.copy()
    u = expected_torques(actions, (3, NU), sim.torque_limit)
    z = None if noise is None else expected_torques(noise, (3, 10), np.inf)
    try:
        obs, reward, term, trunc = sim.task_kernel.step(actions, None, noise)
    except (ValueError, TypeError) as e:
        tally.hit("step", type(e).__name__)
        assert u is None or (noise is not None and z is None), f"refused good input: {e}"
        assert str(e).split(":")[0] in ("actions", "noise"), e
        assert np.array_equal(sim.batch.state, x0)
        return
    tally.hit("step")
    assert u is not None and (noise is None or z is not None)
    assert np.array_equal(sim.task_kernel.torques, u)
    check_result(sim, obs, x0)
    assert reward.shape == (3,) and np.all(reward <= 1.0)


def test_enough_inputs_were_tried(tally):
    """Runs last in this module: each property ran, accepted some inputs and refused some."""
    for name in ("step_single_env", "step"):
        assert tally.counts[name] >= examples(100), tally.counts
        assert tally.outcomes[name]["ok"] >= examples(10), tally.outcomes[name]
        assert sum(v for k, v in tally.outcomes[name].items() if k != "ok") >= examples(10)
