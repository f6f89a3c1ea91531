"""Gymnasium environments of the unicycle, registered on `import unicycle`:
`unicycle/Balance-v0` and `unicycle/Ride-v0` (docs/rl.md).

    env = gymnasium.make("unicycle/Balance-v0", actuation="pattern2")
    envs = gymnasium.make_vec("unicycle/Balance-v0", num_envs=64)  # the native vector env
"""

import gymnasium

from .. import _compat

if not _compat.gymnasium_supported(_compat.gymnasium_version()):
    raise ImportError(_compat.gymnasium_too_old_message(gymnasium.__version__))

from .core import TORQUE_LIMITS, Sim  # noqa: E402  (after the version check)
from .single import UnicycleEnv  # noqa: E402
from .vector import UnicycleVectorEnv  # noqa: E402

#: control steps per episode: 10 s at the default control period dt * frame_skip = 0.01 s
MAX_EPISODE_STEPS = 1000

for _task in ("Balance", "Ride"):
    _id = f"unicycle/{_task}-v0"
    if _id not in gymnasium.registry:
        gymnasium.register(
            id=_id,
            entry_point="unicycle.envs.single:UnicycleEnv",
            vector_entry_point="unicycle.envs.vector:UnicycleVectorEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs={"task": _task.lower()},
        )

__all__ = ["MAX_EPISODE_STEPS", "TORQUE_LIMITS", "Sim", "UnicycleEnv", "UnicycleVectorEnv"]
