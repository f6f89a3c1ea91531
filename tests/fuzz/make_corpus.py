"""Writes the seed corpus of tests/fuzz/fuzz_core.c: one file per situation worth starting from.

The byte layout is the harness's decoder (see fuzz_core.c): model changes, state, forces, dt,
substeps; and, read again from the first byte, a path (check_path: heading, two numbers, kind,
direction, a spline's points) and six queries of it; or, after a first byte 0xC5, a
RideCommands schedule section; or, after 0xC6, a path task section. Run from the repository root:
python tests/fuzz/make_corpus.py
"""

import math
import pathlib
import struct

OUT = pathlib.Path(__file__).resolve().parent / "corpus"


def moderate(x, scale=1.0):
    """tag 1: scale * s / 32768 with s a signed 16-bit integer."""
    s = max(-32768, min(32767, round(x / scale * 32768)))
    return bytes([1]) + struct.pack("<h", s)


def raw(x):
    """tag 5: the 8 bytes of a double (NaN, inf, huge, tiny...)."""
    return bytes([5, 0, 0]) + struct.pack("<d", x)


def zero():
    return bytes([0, 0, 0])


def params(changes=()):
    """(index, factor within +-50 %) or (index, raw value)."""
    out = bytes([len(changes)])
    for i, v in changes:
        if isinstance(v, tuple):
            out += bytes([i, 1]) + raw(v[0])
        else:
            out += bytes([i, 0, (round((v - 1) / 0.5 * 128)) & 0xFF])
    return out


def assembled(psi=0, beta=0, alpha=0, gamma=0, eta=0, x0=0, y0=0, rates=(0, 0, 0, 0, 0)):
    out = bytes([0])
    for v in (psi, beta, alpha, gamma, eta, x0, y0):
        out += raw(v) if abs(v) >= 1 or not math.isfinite(v) else moderate(v)
    for v in rates:
        out += raw(v) if abs(v) >= 3 or not math.isfinite(v) else moderate(v, 3.0)
    return out


def raw_state(values):
    return bytes([1]) + b"".join(raw(v) for v in values)


def torques(pattern, u):
    """pattern 0, 1, 2 (3 is an unknown code) and up to six torques."""
    u = list(u) + [0] * (6 - len(u))
    return bytes([pattern << 1]) + b"".join(raw(v) for v in u)


def forces(Q):
    return bytes([1]) + b"".join(raw(v) for v in Q)


def timing(dt=1e-3, substeps=1):
    return bytes([1]) + raw(dt) + bytes([substeps - 1, 0])


SEEDS = {
    "rest": params() + assembled(beta=0.01, gamma=0.01, alpha=0.01) + torques(1, [0]) + timing(),
    "paper_start": params() + assembled(0, 0.01, 0.01, 0.01) + torques(1, [10, -15, -15, 0.5])
    + timing(1e-3, 2),
    "moving": params() + assembled(0.3, 0.2, 0.1, 0.15, 0.2, 1, 2, (2, 0.5, -0.3, 0.4, 1))
    + torques(2, [1, 0.5, -0.2, 0.3, 0.1, 0.4]) + timing(2e-3, 4),
    "pattern1": params() + assembled(2.0, -0.3) + torques(0, [5, 6, 7]) + timing(),
    "singular_roll": params() + assembled(gamma=math.pi / 2) + torques(1, [0]) + timing(),
    "nan_force": params() + assembled() + forces([0] * 10 + [math.nan]) + timing(),
    "huge_torque": params() + assembled() + torques(1, [0, 0, 0, 1e300]) + timing(),
    "blowup_rate": params() + assembled(rates=(1e6, 0, 0, 1e6, 0)) + torques(1, [0])
    + timing(0.05, 1),
    "jacobian_substeps": params()
    + assembled(1.2, -0.2, 0.4, 0.1, 0.5, 0, 0, (4, 0.3, -0.5, 0.6, 2))
    + torques(1, [2, -1, 0.5, 0.3]) + timing(1e-2, 3),
    "big_dt": params() + assembled(0.5, 0.4, rates=(20, 1, 1, 30, 5)) + torques(1, [50])
    + timing(0.5, 1),
    "raw_state": params() + raw_state([0.1] * 11 + [1.0] * 11) + torques(1, [1]) + timing(),
    "bad_params": params([(0, (-1.0,)), (7, (0.45,))]) + assembled() + torques(1, [0]) + timing(),
    "scaled_params": params([(1, 1.4), (5, 0.9), (10, 1.3), (36, 0.6)])
    + assembled(1, 0.2, rates=(1, 0, 0.2, -0.5, 0)) + torques(2, [1, 2, 3, 4, 5, 6]) + timing(),
    "hanging": params([(36, (-9.81,))]) + assembled(0.1, 3.0) + torques(1, [0]) + timing(1e-2, 3),
    "zero_dt": params() + assembled() + torques(1, [0]) + bytes([1]) + zero() + bytes([0, 255, 2]),
}


def num(x):
    """a path number: moderate on a scale of 1 when it fits in 16 bits, else raw"""
    return moderate(x) if math.isfinite(x) and abs(x) < 1 else raw(x)


def path(kind, heading=0.0, b=0.0, c=0.0, direction=1, points=(), through=1, repeat=()):
    """check_path's bytes: kind 0 line (heading, x = b, y = c), 1 circle, 2 figure-eight
    (radius b), 3 spline (points, start heading; the indices in `repeat` copy the point
    before them)"""
    out = num(heading) + num(b) + num(c) + bytes([kind, direction + 1])
    if kind == 3:
        out += bytes([len(points), through])
        for i, (x, y) in enumerate(points):
            out += bytes([0]) if i in repeat else bytes([1]) + num(x) + num(y)
    return out


def queries(*rows):
    """(s, x, y, hint or None, window or None) for each of the six queries"""
    out = b""
    for s, x, y, hint, window in rows:
        out += num(s) + num(x) + num(y) + num(0.0 if hint is None else hint)
        out += bytes([1]) + num(window) if window is not None else bytes([0])
        out += bytes([hint is not None])
    return out


LANE = [(1, 0), (2, 0), (3, 0), (6, 0.5), (7, 0.5), (8, 0.5), (9, 0.5)] + [
    (9 + 2 * k, 0.5) for k in range(1, 28)]
SEEDS.update({
    "path_lane_change": path(3, points=LANE) + queries(
        (10.0, 5.0, 0.3, 4.9, None), (-3.0, 62.0, 0.4, None, None), (70.0, 0.0, 0.0, 0.0, 2.0),
        (30.0, 30.0, -1.0, 29.0, 0.5), (0.0, 1.0, 1.0, None, None), (64.0, 70.0, 0.5, 80.0, None)),
    "path_repeated_points": path(3, 0.4, points=[(1, 0), (2, 1), (2, 1), (3, 0)], repeat=(2,))
    + queries((1.0, 1.0, 0.0, None, None)),
    "path_hostile_spline": path(3, math.pi, points=[(1e308, 0), (-1e308, 5), (math.nan, 0)])
    + queries((1.0, 0.5, 0.5, None, None)),
    "path_overflow": path(3, points=[(1e308, 0), (-1e308, 0)])
    + queries((0.0, 0.0, 0.0, None, None)),
    "path_huge_points": path(3, 0.0, points=[(1e300, 1e300), (3e300, -1e300), (1e300, 2e-300)],
                             through=0) + queries((1e300, 1e300, 1e300, 1e300, 1e300)),
    "path_circle_hostile_queries": path(1, b=1.5) + queries(
        (math.nan, 0.0, 1.0, 0.0, None), (math.inf, 0.0, 1.0, math.inf, None),
        (1e300, 0.3, 0.1, 1e308, 1e308), (-7.0, math.nan, 0.0, None, None),
        (2.0, 0.3, 0.1, 0.0, 0.0), (3.0, 0.0, 1.5, 1e300, None)),
    "path_eight_huge": path(2, b=1e6) + queries(
        (1e12, 3.0, 1.0, None, None), (-1e12, 0.0, 0.0, 1e12, 1e6), (1.0, 1e6, -1e6, None, None)),
    "path_bad_radius": path(1, b=-1.0, direction=0) + queries((0.0, 0.0, 0.0, None, None)),
    "path_line_nan": path(0, math.nan, 1.0, 2.0) + queries((0.0, 0.0, 0.0, None, None)),
})


def schedule(segment, ramp, probability, command_range=(0.0, 1.0, -math.pi, math.pi), n=3,
             steps=4):
    """A RideCommands section (first byte 0xC5): the schedule config as raw doubles, n envs,
    their reset draws (bytes of a fixed pattern), a time, then steps (a reset mask and
    step-count jumps each)."""
    head = bytes([0xC5]) + b"".join(raw(v) for v in (*segment, *ramp, probability,
                                                      *command_range))
    draws = bytes((97 * k + 13) % 256 for k in range(n * 2 * (11 + 5 * 29)))
    tail = raw(7.5) + bytes([steps - 1])
    for k in range(steps):
        tail += bytes([0b101 if k == 1 else 0]) + bytes([k * 3 % 7] * n)
    return head + bytes([n - 1]) + draws + tail


SEEDS.update({
    "schedule_ok": schedule((0.05, 0.4), (0.0, 0.3), 0.5),
    "schedule_steps_only": schedule((2.0, 4.0), (1.0, 3.0), 0.0, n=9),
    "schedule_nan_segment": schedule((math.nan, math.nan), (1.0, 3.0), 0.5),
    "schedule_inf_segment": schedule((math.inf, math.inf), (1.0, 3.0), 0.5),
    "schedule_huge_segment": schedule((1e300, 1e300), (1.0, 3.0), 0.5),
    "schedule_reversed": schedule((3.0, 2.0), (2.0, 1.0), 1.5),
    "schedule_nan_ramp": schedule((2.0, 4.0), (math.nan, 1.0), math.nan),
    "schedule_reversed_speeds": schedule((2.0, 4.0), (1.0, 3.0), 0.5, (1.0, 0.0, 0.0, 1.0)),
})


def path_task(radius=(1.5, 3.0), shift=(0.5, 1.0), off_path=1.0, weight=0.25,
              preview=(0.5, 1.0), speed=(0.3, 0.8), n=4, steps=3, hostile=(), params=None):
    """A path task section (first byte 0xC6): its options as raw doubles, n envs, their
    reset draws (bytes of a fixed pattern: doubles and the kind's 32-bit draws), then steps
    (a reset mask, and per env a flag and, when set, a position and closest point from
    `hostile`), then a set_path's parameters."""
    head = bytes([0xC6]) + b"".join(raw(v) for v in (*radius, *shift, off_path, weight,
                                                      *preview, *speed))
    draws = b""
    for i in range(n):   # 11 reset draws, the kind's 32 bits (kind i % 3), 3 or 5 draws
        kind = i % 3
        word = ((kind << 32) + (1 << 31)) // 3 + 1      # (word * 3) >> 32 == kind
        more = 5 if kind == 2 else 3
        draws += bytes((89 * (i * 16 + k) + 7) % 256 for k in range(22))
        draws += struct.pack("<I", word)
        draws += bytes((53 * (i * 8 + k) + 11) % 256 for k in range(2 * more))
    tail = bytes([steps - 1])
    for k in range(steps):
        tail += bytes([0b10 if k == 1 else 0])
        for i in range(n):
            if hostile and (i + k) % 2 == 0:
                x, y, s = hostile[(i + k) % len(hostile)]
                tail += bytes([1]) + raw(x) + raw(y) + raw(s)
            else:
                tail += bytes([0])
    q = params or (2.0, 2.0, 1.0, 0.7, 3.0)
    tail += b"".join(raw(v) for v in q) + bytes([int(q[0]) + 1])
    return head + bytes([n - 1]) + draws + tail


SEEDS.update({
    "path_task_ok": path_task(),
    "path_task_hostile_positions": path_task(n=9, steps=4, hostile=(
        (math.nan, 0.0, 0.0), (1e308, -1e308, 1.0), (0.5, 3.0, 1e308), (0.2, 0.1, math.inf),
        (-5.0, 2.0, -1e6))),
    "path_task_wide_shift": path_task(shift=(10.0, 10.0), radius=(1000.0, 1000.0),
                                      preview=(100.0, 0.0), off_path=100.0),
    "path_task_nan_radius": path_task(radius=(math.nan, 3.0)),
    "path_task_reversed": path_task(radius=(3.0, 1.5), shift=(1.0, 0.5)),
    "path_task_inf_weight": path_task(weight=math.inf, off_path=0.0),
    "path_task_bad_set_path": path_task(params=(1.0, 1e300, 1.0, 0.0, 0.0)),
    "path_task_nan_set_path": path_task(params=(2.0, 2.0, -1.0, math.nan, 3.0)),
})


def main():
    OUT.mkdir(exist_ok=True)
    for name, data in SEEDS.items():
        (OUT / name).write_bytes(data)
    print(f"{len(SEEDS)} seeds in {OUT}")


if __name__ == "__main__":
    main()
