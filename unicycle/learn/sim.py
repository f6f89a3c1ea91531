"""Many envs of one task in one batch, stepped differentiably.

`DiffEnv` owns an `unicycle.envs.env_batch.EnvBatch` (the env layer's kernel: the same C
batch, the same seeded initial-state draws in C) and steps it with a `torch.autograd.Function`
whose forward is the C step and whose backward is exact:

- ``backend="torch"`` (the default): `unicycle.torch.step` on the 12-state (x0, y0, z),
  whose backward is the core's reverse mode (`Batch.step_vjp`). Each step re-assembles the
  22-state from the 12-state (the loops closed by Newton), so its trajectories equal the
  env's to rounding, not to the bit.
- ``backend="jacobians"``: the core's forward-mode step Jacobians, `Batch.step_jacobians(u,
  full=True)`, which also returns the step's end state bit for bit (the env's own
  trajectory); the backward is ``(A^T g, B^T g)``. About 4-8x a plain step per env.

The state it carries is the 10-state z of `unicycle.linearize` (psi, alpha, gamma, beta, eta
and their rates): Balance and Ride read nothing else (the contact point x0, y0 stays in the C
batch and needs no gradient here).
"""

from __future__ import annotations

import numpy as np
import torch

from ..envs.env_batch import EnvBatch
from ..linearize import FREE_IDX
from ..model import NQ
from . import task as T

#: columns of the 22-state that make z
Z_COLS = np.array(list(FREE_IDX) + [NQ + i for i in FREE_IDX])


class _JacobianStep(torch.autograd.Function):
    """z_next = step(z, u) of the batch's current state (which z's value must be), with the
    backward of the step Jacobians. The batch is moved to the end state."""

    @staticmethod
    def forward(ctx, z, u, env):
        b = env.batch
        A, B, _, x_next, status = b.step_jacobians(u.detach().numpy(), full=True)
        b.state[:] = x_next
        env.status = status
        ctx.save_for_backward(torch.from_numpy(A), torch.from_numpy(B))
        return torch.from_numpy(x_next[:, Z_COLS].copy())

    @staticmethod
    def backward(ctx, g):
        A, B = ctx.saved_tensors
        g = torch.nan_to_num(g)  # a failed env's rows carry no gradient
        gz = torch.einsum("ni,nij->nj", g, A)
        gu = torch.einsum("ni,nij->nj", g, B)
        return gz, gu, None


class DiffEnv:
    """n envs of `task` ("balance" or "ride", the -v1 ids' defaults: normalized actions,
    PATTERN 2) for learning through the step. `seed` seeds env i with the stream of
    `SeedSequence(seed).spawn(n)[i]` (disjoint from examples/evaluate.py's, which seeds 0..99
    as single envs). Other keyword arguments go to `EnvBatch` (e.g. `randomize`)."""

    def __init__(self, n, task="ride", seed=0, threads=1, max_steps=1000, backend="torch",
                 **kwargs):
        kwargs.setdefault("normalized_actions", True)
        self.sim = EnvBatch(n, task=task, threads=threads, **kwargs)
        if backend not in ("jacobians", "torch"):
            raise ValueError(f"backend: expected 'jacobians' or 'torch', got {backend!r}")
        self.backend = backend
        self.n, self.task, self.max_steps = n, task, max_steps
        self.batch = self.sim.batch
        s = self.sim
        self.limit = torch.from_numpy(s.torque_limit.copy())
        self.obs_high = torch.from_numpy(s.obs_high.astype(np.float64))
        self.fall_roll, self.fall_pitch = s.fall_roll, s.fall_pitch
        tc = s.task_config
        self.reward_kw = dict(fall_roll=s.fall_roll, fall_pitch=s.fall_pitch,
                              effort_weight=tc.effort_weight)
        if task == "ride":
            self.reward_kw.update(speed_scale=tc.speed_scale, heading_scale=tc.heading_scale)
        children = np.random.SeedSequence(seed).spawn(n + 1)
        s.seed([np.random.default_rng(c) for c in children[:n]],
               np.random.default_rng(children[n]))
        s.reset_all()
        self.t = np.zeros(n, dtype=np.int64)
        self.status = np.zeros(n, dtype=np.int32)
        self.z = self._z_now()
        self.xy = self.batch.state[:, :2].copy()  # the contact point (the torch backend's)

    def set_state(self, x):
        """Put every env at the 22-states x (n, 22); returns their z."""
        self.batch.state[:] = x
        self.xy = np.array(x[:, :2])
        self.z = self._z_now()
        return self.z

    # the per-env quantities the task formulas read
    @property
    def r_w(self):
        from ..params import columns
        return torch.from_numpy(self.sim.params_rows[:, columns("r_w")].reshape(-1).copy())

    @property
    def command(self):
        return torch.from_numpy(self.sim.command.copy()) if self.task == "ride" else None

    def _z_now(self):
        return torch.from_numpy(self.batch.state[:, Z_COLS].copy())

    def observe(self, z):
        return T.observe(z, self.command, self.r_w if self.task == "ride" else None,
                         self.obs_high)

    def torques(self, a):
        return T.torques(a, self.limit)

    def reward(self, z, u, through_caps=False):
        kw = dict(self.reward_kw)
        if self.task == "ride":
            kw.update(command=self.command, r_w=self.r_w, through_caps=through_caps)
        return T.reward(z, u, self.limit, **kw)

    def step(self, z, a, through_caps=False):
        """One control step from z (the batch's state, with its autograd history) under
        normalized actions a (n, nu): returns (z_next, reward, fell, timed_out); z_next and
        reward carry the gradient."""
        u = self.torques(a)
        if self.backend == "jacobians":
            z1 = _JacobianStep.apply(z, u, self.sim)
        else:
            z1 = self._torch_step(z, u)
        r = self.reward(z1, u, through_caps)
        self.t += 1
        fell = T.fallen(z1, self.fall_roll, self.fall_pitch).numpy() | (self.status != 0)
        timed_out = (self.t >= self.max_steps) & ~fell
        return z1, r, fell, timed_out

    def _torch_step(self, z, u):
        from .. import torch as ut

        x12 = torch.cat([torch.from_numpy(self.xy), z], dim=1)
        x1, status = ut.step(x12, u, dt=self.sim.control_dt, substeps=self.sim.frame_skip,
                             actuation=self.sim.actuation, params=self.sim.params_rows,
                             return_status=True)
        self.status = status.numpy().copy()
        self.xy = x1[:, :2].detach().numpy().copy()
        return x1[:, 2:]

    def reset(self, mask, z):
        """Envs in `mask` to fresh initial states (their own streams, in C); returns z with
        those rows replaced (no gradient through them) and the others unchanged."""
        if not mask.any():
            return z
        self.sim.reset_now(mask)
        self.t[mask] = 0
        self.status[mask] = 0
        self.xy[mask] = self.batch.state[mask, :2]
        m = torch.from_numpy(mask)[:, None]
        return torch.where(m, self._z_now(), z)
