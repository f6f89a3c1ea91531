"""Floating-point operations per env-step, counted from the code rather than guessed.

Generated kernels (csrc/gen/dynamics_gen.c): binary + - * / in every statement, pow(x, k)
as k - 1 multiplies; sin/cos calls are counted apart (libm evaluates each in ~20-40 flops).
The dense KKT solve (csrc/solve.c) is counted from its loop bounds. Projection and the
RKG combination are counted from their loops with one Newton iteration (what a step takes).
"""

from __future__ import annotations

import re

from .numpy_peer import GEN

N, C, R = 11, 6, 8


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


def dense_solve():
    fwd = sum(2 * k * R + R for k in range(N))
    acc = N * C * R * 2
    small = _cholesky(C) + 2 * sum(2 * i + 1 for i in range(C))
    back = N * C * 2 + sum(2 * (N - 1 - i) + 1 for i in range(N))
    return _cholesky(N) + N + fwd + acc + small + back


def per_env_step():
    """(flops, trig calls) of one Runge-Kutta-Gill step with projection."""
    mb, mb_t = generated("ucg_mass_bias")
    jac, jac_t = generated("ucg_loop_jacobian")
    bias, bias_t = generated("ucg_loop_bias")
    loop, loop_t = generated("ucg_loop")
    rolling = 4 + 4  # A's rolling rows and their bias
    accel = mb + 2 * N + jac + bias + rolling + dense_solve()
    rkg = 2 * 22 * (1 + 2 + 2) + 22 * 8
    project = 2 * loop + jac + 2 * (6 + 4) + jac + 2 * (4 + 6) + 4
    flops = 4 * accel + rkg + project
    trig = 4 * (mb_t + jac_t + bias_t + 2) + 2 * loop_t + 2 * jac_t + 2
    return flops, trig
