"""Observation and action spaces of an `EnvBatch` (float32 Boxes; units in docs/rl.md)."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces


def observation_space(sim):
    return spaces.Box(-sim.obs_high, sim.obs_high, dtype=np.float32)


def action_space(sim):
    high = np.ones(sim.nu) if sim.normalized_actions else sim.torque_limit
    return spaces.Box(-high.astype(np.float32), high.astype(np.float32), dtype=np.float32)
