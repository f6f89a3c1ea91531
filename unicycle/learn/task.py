"""The Balance/Ride task formulas of `csrc/lanes/task.inl` in torch, differentiable.

States here are the 10 independent states of `unicycle.linearize`,
``z = (psi, alpha, gamma, beta, eta, psi', alpha', gamma', beta', eta')`` (a 12-state with
the contact point in front, as `unicycle.torch.step` uses, is accepted too: the last 10
columns are read). Every function works on (n, ...) float64 tensors; per-env parameters
(`r_w`) may be (n,) tensors. The formulas are the C kernel's term for term (same order of
operations, so they agree to rounding, tests/test_learn.py):

- torques: ``clip(a, -1, 1) * limit`` (normalized actions, the -v1 ids);
- observation: roll, pitch, their rates, yaw rate, wheel rate, wrapped turntable angle and
  its rate, sin/cos of the crank, then (Ride) ``v_cmd``, ``v_err = v_cmd - r_w psi'``,
  ``heading_err = wrap(alpha_cmd - alpha)``; clipped to ``+-obs_high``;
- reward, Balance ``1 - tilt - w effort``, Ride
  ``1 - tilt/2 - min(1, |v_err|/speed_scale)/4 - min(1, |heading_err|/heading_scale)/4 - w effort``;
- fall: ``|gamma| > fall_roll or |beta| > fall_pitch`` (or a non-finite state).

The clips and caps have zero gradient past their bounds, as the C functions have no slope there.
"""

from __future__ import annotations

import math

import torch

#: columns of z
PSI, ALPHA, GAMMA, BETA, ETA, DPSI, DALPHA, DGAMMA, DBETA, DETA = range(10)


def _z(x):
    return x[..., -10:]


def wrap(a):
    """Angles to [-pi, pi), as NumPy's ``remainder(a + pi, 2 pi) - pi`` (the C task's wrap);
    derivative 1."""
    return torch.remainder(a + math.pi, 2 * math.pi) - math.pi


def torques(a, limit):
    """Normalized actions (n, nu) -> torques (N m): clipped to [-1, 1], times the limits."""
    return torch.clamp(a, -1.0, 1.0) * limit


def errors(x, command, r_w):
    """Ride's (v_err (m/s), heading_err (rad)) of states x under commands (n, 2)."""
    z = _z(x)
    v_err = command[:, 0] - r_w * z[:, DPSI]
    h_err = wrap(command[:, 1] - z[:, ALPHA])
    return v_err, h_err


def observe(x, command=None, r_w=None, obs_high=None):
    """The observation (n, 10) of Balance, or (n, 13) of Ride when `command` is given,
    clipped to +-obs_high (a tensor of the obs size) when given."""
    z = _z(x)
    cols = [z[:, GAMMA], z[:, BETA], z[:, DGAMMA], z[:, DBETA], z[:, DALPHA], z[:, DPSI],
            wrap(z[:, ETA]), z[:, DETA], torch.sin(z[:, PSI]), torch.cos(z[:, PSI])]
    if command is not None:
        v_err, h_err = errors(x, command, r_w)
        cols += [command[:, 0], v_err, h_err]
    obs = torch.stack(cols, dim=1)
    if obs_high is not None:
        obs = torch.maximum(torch.minimum(obs, obs_high), -obs_high)
    return obs


def tilt_cost(x, fall_roll=0.5, fall_pitch=0.5):
    z = _z(x)
    g, b = z[:, GAMMA] / fall_roll, z[:, BETA] / fall_pitch
    return 0.5 * (g * g) + 0.5 * (b * b)


def effort_cost(u, limit):
    s = torch.zeros_like(u[:, 0])
    for k in range(u.shape[1]):  # the C sum's order
        f = u[:, k] / limit[k]
        s = s + f * f
    return s / u.shape[1]


def _capped(err, scale, through=False):
    f = torch.abs(err) / scale
    c = torch.clamp(f, max=1.0)
    if through:  # the capped value, the linear term's slope (straight-through)
        return f - (f - c).detach()
    return c


def reward(x, u, limit, command=None, r_w=None, fall_roll=0.5, fall_pitch=0.5,
           effort_weight=0.05, speed_scale=2.0, heading_scale=1.0, through_caps=False):
    """The reward (n,) after a step to states x under torques u (N m): Balance without a
    command, Ride with one. With ``through_caps=True`` the value is the same but Ride's
    capped tracking terms pass the slope of their linear part past the caps (a heading error
    beyond 1 rad otherwise has no gradient back toward the command)."""
    tilt = tilt_cost(x, fall_roll, fall_pitch)
    effort = effort_cost(u, limit)
    if command is None:
        return 1.0 - tilt - effort_weight * effort
    v_err, h_err = errors(x, command, r_w)
    return (1.0 - 0.5 * tilt - 0.25 * _capped(v_err, speed_scale, through_caps)
            - 0.25 * _capped(h_err, heading_scale, through_caps) - effort_weight * effort)


def fallen(x, fall_roll=0.5, fall_pitch=0.5):
    """(n,) bool: past a fall limit, or a non-finite state."""
    z = _z(x)
    return ((z[:, GAMMA].abs() > fall_roll) | (z[:, BETA].abs() > fall_pitch)
            | ~torch.isfinite(z).all(dim=1))
