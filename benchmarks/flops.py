"""Floating-point operations per env-step, counted from the code rather than guessed.

Generated kernels (csrc/gen/dynamics_gen.c): binary + - * / in every statement, pow(x, k)
as k - 1 multiplies; sines and cosines are counted apart (libm evaluates each in ~20-40
flops). The elimination solve (csrc/solve.c) is counted from its loop bounds. Projection
and the RKG combination are counted from their loops with one Newton iteration.
"""

from __future__ import annotations

import re

from .numpy_peer import GEN


def _body(source, name):
    return re.search(r"void " + name + r"\([^)]*\)\n\{\n(.*?)\n\}", source, re.DOTALL).group(1)


def generated(name):
    """(flops, trig calls) of one call of a generated function."""
    body = _body(GEN.read_text(), name)
    flops = trig = 0
    for stmt in body.splitlines():
        if "=" not in stmt:
            continue
        rhs = stmt.split("=", 1)[1]
        trig += len(re.findall(r"\b(sin|cos)\(", rhs))
        flops += sum(int(k) - 1 for k in re.findall(r"pow\([^,]+,\s*(\d+)\)", rhs))
        rhs = re.sub(r"pow\(", "(", rhs)
        flops += len(re.findall(r"[*/+]", rhs))
        flops += len(re.findall(r"[\w)\]]\s*-", rhs))  # binary minus only
    return flops, trig


def _cholesky(n):
    return sum(2 * j + 2 + (n - 1 - j) * (2 * j + 1) for j in range(n))


NU, NF = 9, 5
SOLVE2 = 3 + 2 * 4 + 2  # det, two numerators, two divisions


def elimination_solve():
    """csrc/solve.c: null-space basis, M9 G, the 5x5 reduced system, back to qdd."""
    basis = 6 * SOLVE2
    forces = 4
    mg = NU * (2 * 2 * NU + 2 * 4 + 2)          # psi and beta columns, M9 a0, rhs
    reduced = 2 * NF * 2 * NU + 2 * 2 * NU         # psi/beta rows of R and f
    chol = _cholesky(NF) + 2 * sum(2 * i + 1 for i in range(NF))
    back = NU * 4 + 8
    return basis + forces + mg + reduced + chol + back


def per_env_step():
    """(flops, sin/cos values) of one Runge-Kutta-Gill step with projection."""
    mb = generated("ucg_mass9")[0] + generated("ucg_bias9")[0]
    jac, _ = generated("ucg_loop_jacobian")
    bias, _ = generated("ucg_loop_bias")
    loop, _ = generated("ucg_loop")
    trig_call = 9 + 4  # nine angles, four of them sums
    accel = trig_call + mb + 2 * NU + jac + bias + elimination_solve()
    rkg = 2 * 22 * (1 + 2 + 2) + 22 * 8
    # one Newton iteration: residual, Jacobian, two 2x2 solves, residual again; then rates
    project = 2 * (trig_call + loop) + jac + 2 * SOLVE2 + 4 + jac + 2 * (4 + SOLVE2) + 4
    flops = 4 * accel + rkg + project
    trig = 18 * (4 + 2)  # uci_trig: per evaluation and per projection residual
    return flops, trig
