"""Physical parameters of the unicycle (Table 1 of the paper, SI units)."""

from __future__ import annotations

import dataclasses

import numpy as np

from . import _core

Triple = tuple[float, float, float]

# the layout of the C struct ucParams, read from the core (csrc/model.c): one source
#: names of the 37 packed parameter slots, in C order (triples as I_w[0] ...)
FIELDS = tuple(name for name, _ in _core.PARAMS)
#: the range each slot is held to by the core's check: "> 0", ">= 0" or "finite"
RULES = dict(_core.PARAMS)
NPARAM = len(FIELDS)
#: Table 1 (csrc/model.c uc_default_params), slot by slot
_TABLE1 = dict(zip(FIELDS, _core.default_params().tolist()))
#: Params field -> first slot and width (1, or 3 for an inertia triple), in C order
LAYOUT = {}
for _k, _slot in enumerate(FIELDS):
    _name = _slot.split("[")[0]
    _first, _width = LAYOUT.get(_name, (_k, 0))
    LAYOUT[_name] = (_first, _width + 1)
_TRIPLES = tuple(n for n, (_, w) in LAYOUT.items() if w == 3)


def columns(name: str) -> list[int]:
    """The parameter-table columns of a Params field (KeyError for an unknown one)."""
    k, width = LAYOUT[name]
    return list(range(k, k + width))


def _default(name):
    k, width = LAYOUT[name]
    return _TABLE1[FIELDS[k]] if width == 1 else tuple(_TABLE1[f] for f in FIELDS[k:k + 3])


class _ParamsMethods:
    """Masses (kg), lengths (m), principal inertias (kg m^2, body frames, (x, y, z)),
    viscous friction (N m s/rad) and gravity (m/s^2, along -z).

    Defaults are Table 1 of Sheng & Yamafuji (1995) as the C core holds it
    (`uc_default_params`), except I_2: a shank lies along its own z axis, so it has no
    inertia about z (docs/api.md). The ranges are checked by the core (`uc_params_check`).

    Masses: m_w wheel, m_b body, m_1 one thigh (links 1, 3), m_2 one shank (links 2, 4),
    m_t turntable. Lengths (frames: docs/dynamics.md):
    e1 wheel axle to hip, along the body; e2 half a thigh (hip to the thigh's centre of mass;
    the thigh is 2 e2 long); e3 crank radius (axle to pedal); e4 half a shank (pedal to the
    shank's centre of mass; the shank is 2 e4 long); e5 axle to the body's centre of mass;
    e6 axle to the turntable's centre; r_w wheel radius; r_t turntable radius.
    Inertias I_w, I_b, I_1 (thighs), I_2 (shanks), I_t about each body's centre of mass.
    Friction f_psi wheel spin, f_alpha yaw, f_beta pitch, f_th1..f_th4 the four leg joints,
    f_eta turntable.
    """

    def __post_init__(self):
        for name, (_, width) in LAYOUT.items():
            v = getattr(self, name)
            if width == 1:
                if isinstance(v, bool) or not isinstance(v, (int, float, np.integer,
                                                             np.floating)):
                    raise TypeError(f"Params.{name}: expected a real number, got "
                                    f"{type(v).__name__}")
                object.__setattr__(self, name, float(v))
                continue
            try:
                if isinstance(v, (str, bytes)):  # "123" would read as (1, 2, 3)
                    raise TypeError
                t = tuple(float(x) for x in v)
            except (TypeError, ValueError):
                raise TypeError(f"Params.{name}: expected (x, y, z) inertias, got {v!r}") from None
            if len(t) != 3:
                raise ValueError(f"Params.{name}: expected 3 finite inertias, got {v!r}")
            object.__setattr__(self, name, t)
        status, k = _core.check_params(self.to_array())
        if status == 0:
            return
        if _core.STATUS[status][0] == "param":
            name = FIELDS[k].split("[")[0]
            rule = RULES[FIELDS[k]]
            want = "a finite value" if rule == "finite" else f"a finite value {rule}"
            raise ValueError(f"Params.{name}: expected {want}, got {getattr(self, name)}")
        lo, hi = self.e1 - self.e3, self.e1 + self.e3
        raise ValueError(
            "Params: the leg loops cannot close for every crank angle: the hip-pedal "
            f"distance spans [{lo:.4g}, {hi:.4g}] m (e1 -/+ e3) but a knee exists only for "
            f"distances strictly inside ({abs(2 * self.e2 - 2 * self.e4):.4g}, "
            f"{2 * self.e2 + 2 * self.e4:.4g}) m (|2 e2 - 2 e4|, 2 e2 + 2 e4)")

    def to_array(self) -> np.ndarray:
        """The 37 float64 values in the C layout (`FIELDS`)."""
        out = []
        for name, (_, width) in LAYOUT.items():
            v = getattr(self, name)
            out.extend(v) if width == 3 else out.append(v)
        return np.array(out, dtype=np.float64)

    @classmethod
    def from_array(cls, a) -> Params:
        a = np.asarray(a, dtype=np.float64)
        if a.shape != (NPARAM,):
            raise ValueError(f"params array: expected shape ({NPARAM},), got {a.shape}")
        kw = {name: float(a[k]) if width == 1 else tuple(float(x) for x in a[k:k + 3])
              for name, (k, width) in LAYOUT.items()}
        return cls(**kw)

    def replace(self, **changes) -> Params:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)

    def scaled(self, **factors) -> Params:
        """A copy with fields multiplied, e.g. ``p.scaled(m_b=2)`` (triples scale all three)."""
        changes = {}
        fields = [f.name for f in dataclasses.fields(self)]
        for name, f in factors.items():
            if name not in fields:
                raise TypeError(f"Params.scaled: unknown field {name!r}; the fields are "
                                f"{', '.join(fields)}")
            v = getattr(self, name)
            changes[name] = tuple(x * f for x in v) if isinstance(v, tuple) else v * f
        return self.replace(**changes)


#: the parameters of one unicycle, a frozen dataclass whose fields (names, order, Table 1
#: defaults) are the core's ucParams
Params = dataclasses.make_dataclass(
    "Params",
    [(name, Triple if width == 3 else float, dataclasses.field(default=_default(name)))
     for name, (_, width) in LAYOUT.items()],
    bases=(_ParamsMethods,), frozen=True)
Params.__module__, Params.__doc__ = __name__, _ParamsMethods.__doc__
