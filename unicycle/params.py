"""Physical parameters of the unicycle (Table 1 of the paper, SI units)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

Triple = tuple[float, float, float]

# order of the C struct ucParams (csrc/unicycle.h): the packed float64 layout
_SCALARS_HEAD = ("m_w", "m_b", "m_1", "m_2", "m_t", "e1", "e2", "e3", "e4", "e5", "e6", "r_w",
                 "r_t")
_TRIPLES = ("I_w", "I_b", "I_1", "I_2", "I_t")
_SCALARS_TAIL = ("f_psi", "f_alpha", "f_beta", "f_th1", "f_th2", "f_th3", "f_th4", "f_eta", "g")
_MASSES = ("m_w", "m_b", "m_1", "m_2", "m_t")
_LENGTHS = ("e1", "e2", "e3", "e4", "r_w")

NPARAM = len(_SCALARS_HEAD) + 3 * len(_TRIPLES) + len(_SCALARS_TAIL)

#: names of the 37 packed parameter slots, in C order (triples as I_w[0] ...)
FIELDS = (_SCALARS_HEAD + tuple(f"{t}[{k}]" for t in _TRIPLES for k in range(3))
          + _SCALARS_TAIL)


@dataclasses.dataclass(frozen=True)
class Params:
    """Masses (kg), lengths (m), principal inertias (kg m^2, body frames, (x, y, z)),
    viscous friction (N m s/rad) and gravity (m/s^2, along -z).

    Defaults are Table 1 of Sheng & Yamafuji (1995), except I_2: a shank lies along
    its own z axis, so it has no inertia about z (DESIGN.md).

    Masses: m_w wheel, m_b body, m_1 one thigh (links 1, 3), m_2 one shank (links 2, 4),
    m_t turntable. Lengths (frames and figures: DESIGN.md, docs/dynamics.md):
    e1 wheel axle to hip, along the body; e2 half a thigh (hip to the thigh's centre of mass;
    the thigh is 2 e2 long); e3 crank radius (axle to pedal); e4 half a shank (pedal to the
    shank's centre of mass; the shank is 2 e4 long); e5 axle to the body's centre of mass;
    e6 axle to the turntable's centre; r_w wheel radius; r_t turntable radius.
    Inertias I_w, I_b, I_1 (thighs), I_2 (shanks), I_t about each body's centre of mass.
    Friction f_psi wheel spin, f_alpha yaw, f_beta pitch, f_th1..f_th4 the four leg joints,
    f_eta turntable.
    """

    m_w: float = 1.0
    m_b: float = 3.5
    m_1: float = 0.5
    m_2: float = 0.5
    m_t: float = 2.0
    e1: float = 0.43
    e2: float = 0.215
    e3: float = 0.12
    e4: float = 0.215
    e5: float = 0.33
    e6: float = 0.66
    r_w: float = 0.20
    r_t: float = 0.4
    I_w: Triple = (0.014, 0.029, 0.014)
    I_b: Triple = (0.032, 0.033, 0.0012)
    I_1: Triple = (0.0, 0.0077, 0.0077)
    I_2: Triple = (0.0077, 0.0077, 0.0)
    I_t: Triple = (0.108, 0.108, 0.216)
    f_psi: float = 0.25
    f_alpha: float = 0.25
    f_beta: float = 0.15
    f_th1: float = 0.15
    f_th2: float = 0.15
    f_th3: float = 0.15
    f_th4: float = 0.15
    f_eta: float = 0.2
    g: float = 9.81

    def __post_init__(self):
        for name in _SCALARS_HEAD + _SCALARS_TAIL:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise TypeError(f"Params.{name}: expected a real number, got {type(v).__name__}")
            if not math.isfinite(v):
                raise ValueError(f"Params.{name}: expected a finite value, got {v}")
            object.__setattr__(self, name, float(v))
        for name in _TRIPLES:
            v = getattr(self, name)
            try:
                if isinstance(v, (str, bytes)):  # "123" would read as (1, 2, 3)
                    raise TypeError
                t = tuple(float(x) for x in v)
            except (TypeError, ValueError):
                raise TypeError(f"Params.{name}: expected (x, y, z) inertias, got {v!r}") from None
            if len(t) != 3 or not all(math.isfinite(x) for x in t):
                raise ValueError(f"Params.{name}: expected 3 finite inertias, got {v!r}")
            if min(t) < 0:
                raise ValueError(f"Params.{name}: inertias must be >= 0, got {t}")
            object.__setattr__(self, name, t)
        for name in _MASSES + _LENGTHS:
            if getattr(self, name) <= 0:
                raise ValueError(f"Params.{name}: expected > 0, got {getattr(self, name)}")
        for name in ("e5", "e6", "r_t") + _SCALARS_TAIL[:-1]:
            if getattr(self, name) < 0:
                raise ValueError(f"Params.{name}: expected >= 0, got {getattr(self, name)}")
        lo, hi = self.e1 - self.e3, self.e1 + self.e3
        if not (lo > abs(2 * self.e2 - 2 * self.e4) and hi < 2 * self.e2 + 2 * self.e4):
            raise ValueError(
                "Params: the leg loops cannot close for every crank angle: the hip-pedal "
                f"distance spans [{lo:.4g}, {hi:.4g}] m (e1 -/+ e3) but a knee exists only for "
                f"distances strictly inside ({abs(2 * self.e2 - 2 * self.e4):.4g}, "
                f"{2 * self.e2 + 2 * self.e4:.4g}) m (|2 e2 - 2 e4|, 2 e2 + 2 e4)")

    def to_array(self) -> np.ndarray:
        """The 37 float64 values in the C layout (`FIELDS`)."""
        out = [getattr(self, n) for n in _SCALARS_HEAD]
        for t in _TRIPLES:
            out.extend(getattr(self, t))
        out.extend(getattr(self, n) for n in _SCALARS_TAIL)
        return np.array(out, dtype=np.float64)

    @classmethod
    def from_array(cls, a) -> Params:
        a = np.asarray(a, dtype=np.float64)
        if a.shape != (NPARAM,):
            raise ValueError(f"params array: expected shape ({NPARAM},), got {a.shape}")
        kw = {n: float(a[i]) for i, n in enumerate(_SCALARS_HEAD)}
        k = len(_SCALARS_HEAD)
        for t in _TRIPLES:
            kw[t] = tuple(float(x) for x in a[k:k + 3])
            k += 3
        kw.update({n: float(a[k + i]) for i, n in enumerate(_SCALARS_TAIL)})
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
