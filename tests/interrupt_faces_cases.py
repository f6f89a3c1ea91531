"""The Ctrl-C cases of the differentiable calls (tests/test_interrupt_faces.py runs each in its
own interpreter, as tests/test_interrupt.py does, for the reason interrupt_cases.py gives):
`Batch.step_vjp`, and `unicycle.torch.step` forward (without and with a graph) and backward.
Each call runs for seconds uninterrupted on the 2-core test machine; the SIGINT comes 0.3 s
in, and the calling thread polls it between lane groups of envs (docs/reliability.md,
"Interrupts"). `python tests/interrupt_faces_cases.py case_name` runs one; it prints the
latency and exits 0, or raises."""

import numpy as np
from interrupt_cases import LATENCY, interrupted

import unicycle

SUBSTEPS = 200


def case_step_vjp_is_interrupted():
    n = 8192
    b = unicycle.Batch(n, dt=0.01, substeps=SUBSTEPS, threads=2)
    x0 = b.state.copy()
    u = np.zeros((n, b.nu))
    g = np.ones((n, 12))
    latency = interrupted(lambda: b.step_vjp(u, g))
    assert latency < LATENCY
    assert np.array_equal(b.state, x0) and np.all(b.time == 0) and np.all(b.status == 0)
    # the batch is not left busy, and a small call on it is whole
    small = unicycle.Batch(8, dt=0.01, substeps=SUBSTEPS)
    got = b.step_vjp(u, g)
    want = small.step_vjp(u[:8], g[:8])
    for a, w in zip(got, want, strict=True):
        assert np.array_equal(a[:8], w)


def _torch_inputs(n):
    import torch

    from unicycle.linearize import DIFF_STATES

    x = torch.zeros(n, len(DIFF_STATES), dtype=torch.float64)
    x[:, DIFF_STATES.index("gamma")] = 0.01 * torch.arange(n, dtype=torch.float64) / n
    return x, torch.zeros(n, 4, dtype=torch.float64)


def _torch_case(n, graph, backward):

    import unicycle.torch as ut

    x, u = _torch_inputs(n)

    def call():
        xx = x.clone().requires_grad_(graph)
        y = ut.step(xx, u, substeps=SUBSTEPS)
        if backward:
            y.sum().backward()
            return (y.detach(), xx.grad)
        return (y.detach(),)

    latency = interrupted(call)
    assert latency < LATENCY
    # the cached workspace's lock was released and the batch is not left busy (a busy one
    # refuses a reset with RuntimeError)
    from unicycle import _diffstep

    w = _diffstep.options(substeps=SUBSTEPS).workspace(n)
    assert not w.lock.locked()
    w.batch.reset()


def case_torch_forward_is_interrupted():
    _torch_case(65536, graph=False, backward=False)


def case_torch_forward_with_graph_is_interrupted():
    _torch_case(65536, graph=True, backward=False)


def case_torch_backward_is_interrupted():
    # the forward of 8192 envs is ~0.1 s; its backward (the C VJP) seconds
    _torch_case(8192, graph=True, backward=True)


if __name__ == "__main__":
    import signal
    import sys

    signal.signal(signal.SIGINT, signal.default_int_handler)
    globals()[sys.argv[1]]()
