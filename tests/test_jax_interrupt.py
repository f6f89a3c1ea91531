"""Ctrl-C reaches `unicycle.jax.step` and its VJP (docs/reliability.md "Interrupts"): the FFI
handlers (csrc/python/jax_ffi.c) run a long call in slices of about 10 ms and stop after the
one in which a SIGINT arrived (a handler chained in front of Python's counts them; Python's
own still raises KeyboardInterrupt). Each case runs in its own interpreter
(tests/interrupt_cases.py says why), with that file's `interrupted` and `LATENCY` (the bound
grows with the machine's load); each call is sized first on this machine to last about 4 s
uninterrupted, and the signal comes 0.3 s (the VJP: its forward's time plus 0.3 s) in.

    python tests/test_jax_interrupt.py case_name   runs one case
"""

import importlib.util
import os
import pathlib
import subprocess
import sys

import pytest

HERE = pathlib.Path(__file__).resolve()
CASES = ["case_eager_step", "case_eager_vjp", "case_jitted_rollout"]


def _setup():
    """(jax, jnp, uj, the envs n and substeps of a call of about 4 s, its 12-states and
    torques): one 1024-env call of 100 substeps timed (after a warm-up) and scaled"""
    import time

    import jax
    import numpy as np

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    import unicycle.jax as uj

    def inputs(n):
        x = np.zeros((n, 12))
        x[:, 5] = 0.05
        return x, np.zeros((n, 4))

    substeps = 100
    x, u = inputs(1024)
    uj.step(x, u, substeps=substeps, dt=0.01)
    t = time.perf_counter()
    uj.step(x, u, substeps=substeps, dt=0.01)
    per_env = (time.perf_counter() - t) / 1024
    n = int(min(4_000_000, max(4096, 4.0 / per_env)))
    print(f"{per_env * 1e6:.1f} us per env (100 substeps): n = {n}")
    return jax, jnp, uj, n, substeps, *inputs(n)


def _healthy_after(uj, jnp):
    """a call after the interrupt gives the C step's bits (the workspace is whole)"""
    import numpy as np

    from unicycle import _diffstep

    rng = np.random.default_rng(0)
    s, u = rng.normal(0, 0.1, (8, 12)), rng.normal(0, 0.5, (8, 4))
    assert np.array_equal(np.asarray(uj.step(s, u)), _diffstep.step(s, u)[0])


def case_eager_step():
    from interrupt_cases import LATENCY, interrupted

    jax, jnp, uj, n, substeps, x, u = _setup()
    latency = interrupted(lambda: uj.step(x, u, substeps=substeps, dt=0.01))
    assert latency < LATENCY
    _healthy_after(uj, jnp)


def case_eager_vjp():
    """jax.grad eagerly: the forward, then the C VJP (about four times the forward's
    work), the signal aimed at the VJP"""
    import time

    from interrupt_cases import LATENCY, interrupted

    jax, jnp, uj, n, substeps, x, u = _setup()
    n //= 4
    x, u = x[:n], u[:n]
    t = time.perf_counter()
    uj.step(x, u, substeps=substeps, dt=0.01)
    forward = time.perf_counter() - t
    grad = jax.grad(lambda u: jnp.sum(uj.step(x, u, substeps=substeps, dt=0.01)[:, 5]))
    latency = interrupted(lambda: grad(u), after=forward + 0.3)
    assert latency < LATENCY
    _healthy_after(uj, jnp)


def case_jitted_rollout():
    """a jitted lax.scan of 40 steps: the stopped computation raises XLA's error, then
    Python its KeyboardInterrupt at the next bytecode"""
    from interrupt_cases import LATENCY, interrupted

    jax, jnp, uj, n, substeps, x, u = _setup()
    steps = 40
    n = max(1024, n // steps * 4)
    x, u = x[:n], u[:n]

    def rollout(x):
        def body(x, _):
            return uj.step(x, u, substeps=substeps, dt=0.01), None
        return jax.lax.scan(body, x, None, length=steps)[0]

    f = jax.jit(rollout).lower(x).compile()  # no tracing or compiling once the timer runs
    stopped = []

    def call():
        try:
            f(x).block_until_ready()
        except jax.errors.JaxRuntimeError as e:
            stopped.append("unicycle: interrupted" in str(e))
            raise

    latency = interrupted(call)
    assert latency < LATENCY and stopped in ([], [True])
    _healthy_after(uj, jnp)


@pytest.mark.skipif(importlib.util.find_spec("jax") is None, reason="needs jax")
@pytest.mark.parametrize("case", CASES)
def test_jax_interrupt(case):
    root = str(HERE.parents[1])
    res = subprocess.run([sys.executable, str(HERE), case], cwd=root, capture_output=True,
                         text=True, timeout=300, check=False,
                         env={**os.environ, "PYTHONPATH": os.pathsep.join(
                             [root, str(HERE.parent)])})
    print(res.stdout)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "Ctrl-C latency" in res.stdout


if __name__ == "__main__":
    import signal

    # Python's own handler (raises KeyboardInterrupt), whatever the parent installed
    signal.signal(signal.SIGINT, signal.default_int_handler)
    globals()[sys.argv[1]]()
