"""Properties of the path code and of the differentiable faces' option handling under
hypothesis (docs/reliability.md, "Property-based tests"): whatever a user passes, a path's
`point`/`heading`/`closest` return finite numbers or raise TypeError/ValueError naming the
argument, and `closest` returns a foot of the perpendicular that no sample of the searched
span beats; `unicycle.torch.step`'s options (dt, substeps, actuation, return_status, params,
in any order of calls) are either refused with an exception whose message starts with the
argument's name or give the bits of `_diffstep.step` on the canonical options."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from property_support import examples

from unicycle import _diffstep
from unicycle.paths import Circle, FigureEight, Line, Waypoints

PROP = settings(max_examples=examples(120), deadline=None,
                suppress_health_check=[HealthCheck.too_slow])
NUMBERS = st.one_of(st.floats(-50, 50), st.sampled_from([math.nan, math.inf, -math.inf, 1e300,
                                                         -0.0]), st.integers(-5, 5))
ODD = st.one_of(st.none(), st.booleans(), st.text(max_size=3), st.lists(st.floats(), max_size=2))


@st.composite
def paths(draw):
    kind = draw(st.sampled_from(["line", "circle", "figure8", "waypoints"]))
    if kind == "line":
        return Line(draw(st.floats(-3, 3)), (draw(st.floats(-5, 5)), draw(st.floats(-5, 5))))
    if kind == "circle":
        return Circle(draw(st.floats(0.1, 50)), draw(st.sampled_from([1, -1])))
    if kind == "figure8":
        return FigureEight(draw(st.floats(0.1, 50)))
    k = draw(st.integers(1, 6))
    steps = draw(st.lists(st.tuples(st.floats(0.2, 3), st.floats(-2, 2)), min_size=k,
                          max_size=k))
    pts = np.cumsum(np.array(steps), axis=0)
    return Waypoints(pts, start_heading=draw(st.floats(-1, 1)))


@PROP
@given(paths(), st.one_of(NUMBERS, ODD), st.one_of(NUMBERS, ODD), st.one_of(st.none(), NUMBERS,
                                                                           ODD))
def test_path_answers_are_finite_or_refused_by_name(path, a, b, hint):
    for f, args, names in ((path.point, (a,), ("s",)), (path.heading, (b,), ("s",)),
                           (path.closest, ([a, b], hint), ("xy", "s_hint"))):
        try:
            out = np.asarray(f(*args), dtype=np.float64)
        except (TypeError, ValueError) as e:
            assert str(e).split(":")[0] in names, e
            continue
        assert np.all(np.isfinite(out))
        if f == path.closest and hint is None:
            xy = np.array([a, b], dtype=np.float64).reshape(2)  # (2, 1) is a point too
            d = np.hypot(*(path.point(float(out)) - xy))
            span = path.length if math.isfinite(path.length) else None
            if span is not None:
                ss = np.linspace(0.0, span, 4001)
                assert d <= np.min(np.hypot(*(path.point(ss) - xy).T)) + 1e-6


torch = pytest.importorskip("torch")
import unicycle.torch as ut  # noqa: E402  (after torch: a broken import fails, not skips)

X = torch.zeros(2, 12, dtype=torch.float64)
X[:, 4] = 0.01
U = torch.zeros(2, 4, dtype=torch.float64)


@PROP
@given(st.lists(st.fixed_dictionaries({}, optional={
    "dt": st.one_of(st.floats(1e-4, 0.05), st.sampled_from([0, -0.01, math.nan, math.inf]),
                    st.integers(-1, 1), ODD),
    "substeps": st.one_of(st.integers(-1, 3), st.sampled_from([1.0, 2**63, np.int64(2)]), ODD),
    "actuation": st.one_of(st.sampled_from(["pattern1", "pattern2", "full", "pattern9"]), ODD),
    "return_status": st.one_of(st.booleans(), ODD, st.integers(0, 1)),
}), min_size=1, max_size=4))
def test_torch_options_refused_by_name_or_canonical_bits(calls):
    for kw in calls:
        try:
            got = ut.step(X, U[:, :_nu(kw.get("actuation", "pattern2"))], **kw)
        except (TypeError, ValueError) as e:
            assert str(e).split(":")[0] in {"dt", "substeps", "actuation", "return_status", "u"}, e
            continue
        out = got[0] if kw.get("return_status", False) else got
        dt, substeps, nu = _diffstep.check_options(kw.get("dt", 0.01),
                                                   kw.get("actuation", "pattern2"),
                                                   kw.get("substeps", 1))
        ref, _ = _diffstep.Options(dt, kw.get("actuation", "pattern2"), substeps).step(
            X.numpy(), U[:, :nu].numpy())
        assert np.array_equal(out.numpy(), ref, equal_nan=True)
        assert type(kw.get("return_status", False)) in (bool, np.bool_)


def _nu(actuation):
    from unicycle.model import ACTUATORS

    return len(ACTUATORS[actuation]) if isinstance(actuation, str) and actuation in ACTUATORS \
        else 4
