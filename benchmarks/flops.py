"""Floating-point operations per env-step, counted from the code rather than guessed.

Generated kernels (csrc/gen/lanes_gen.h, the one copy): binary + - * / in every statement
(x*x for a square); sines and cosines are counted apart (lane.h's sincos evaluates each in
~30 flops). The elimination (csrc/lanes/step.inl) is counted from its loop bounds. Projection
and the RKG combination are counted from their loops with one Newton iteration.
"""

from __future__ import annotations

import re

from .numpy_peer import LANES


def _body(source, name):
    return re.search(r"UCL_FN\(" + name + r"\)\([^)]*\)\n\{\n(.*?)\n\}", source,
                     re.DOTALL).group(1)


def generated(name):
    """(flops, trig calls) of one call of a generated lane kernel."""
    body = _body(LANES.read_text(), name)
    flops = trig = 0
    for stmt in body.splitlines():
        if "=" not in stmt:
            continue
        rhs = stmt.split("=", 1)[1]
        trig += len(re.findall(r"\b(sin|cos)\(", rhs))
        flops += len(re.findall(r"[*/+]", rhs))
        flops += len(re.findall(r"[\w)\]]\s*-", rhs))  # binary minus only
    return flops, trig


def _cholesky(n):
    return sum(2 * j + 2 + (n - 1 - j) * (2 * j + 1) for j in range(n))


NU, NF = 9, 5
SOLVE2 = 3 + 2 * 4 + 2  # det, two numerators, two divisions


def elimination_solve():
    """csrc/lanes/step.inl's elimination (solve.c's at one lane): null-space basis, M9 G, the 5x5
    reduced system, back to qdd, with the products by structural zeros left out as the code
    leaves them out (gp and gb non-zero at psi or beta and the four legs, M9's leg block
    diagonal)."""
    basis = 6 * SOLVE2                             # gp, gb (position), a0 (rates): 2 blocks each
    forces = 4
    dot_legs = 2 * 4                               # acc + a[k] b[k], k = 4..7
    mg = 9 * 2 + 3 * 2 * dot_legs + 4 * 2 * 2      # 0.0 + M, psi/alpha/beta rows, leg diagonal
    reduced = 5 * (1 + dot_legs)                   # the gp and gb rows of R
    rhs = NU + 3 * (dot_legs + 1) + 4 * 3 + 2 * (1 + dot_legs)  # Q9 - h9 - M9 a0, then G^T
    chol = _cholesky(NF) + 2 * sum(2 * i + 1 for i in range(NF))
    back = 2 + 4 * 4 + 8                           # u1 = a0 + G f, then x0'', y0''
    return basis + forces + mg + reduced + rhs + chol + back


def per_env_step():
    """(flops, sin/cos values) of one Runge-Kutta-Gill step with projection."""
    mb = generated("mass9")[0] + generated("bias9")[0]
    jac, _ = generated("loop_jacobian")
    bias, _ = generated("loop_bias")
    loop, _ = generated("loop")
    trig_call = 9 + 4  # nine angles, four of them sums
    accel = trig_call + mb + 2 * NU + jac + bias + elimination_solve()
    rkg = 2 * 22 * (1 + 2 + 2) + 22 * 8
    # one Newton iteration: residual, Jacobian, two 2x2 solves, residual again; then rates
    project = 2 * (trig_call + loop) + jac + 2 * SOLVE2 + 4 + jac + 2 * (4 + SOLVE2) + 4
    flops = 4 * accel + rkg + project
    # sin and cos of 9 angles per evaluation; the projection's two residuals need psi, alpha and
    # beta once and the four leg angles each time (lanes/step.inl's project)
    trig = 2 * (9 * 4 + 3 + 4 * 2)
    return flops, trig
