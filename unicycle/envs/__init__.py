"""Gymnasium environments of the unicycle, registered on `import unicycle`:
`unicycle/Balance-v1` and `unicycle/Ride-v1` (actions in [-1, 1], scaled by the torque limits),
and `-v0` of each as it was first registered (actions in N m) (docs/rl.md);
`unicycle/RideCommands-v1`: Ride-v1 with commands that change during the episode, and
`unicycle/Path-v1`: follow a random path (docs/motion.md).

    env = gymnasium.make("unicycle/Balance-v1", actuation="pattern2")
    envs = gymnasium.make_vec("unicycle/Balance-v1", num_envs=64)  # the native vector env
"""

import gymnasium

from .. import _compat

if not _compat.gymnasium_supported(_compat.gymnasium_version()):
    raise ImportError(_compat.gymnasium_too_old_message(gymnasium.__version__))

from .env_batch import TORQUE_LIMITS, EnvBatch  # noqa: E402  (after the version check)
from .single import UnicycleEnv  # noqa: E402
from .vector import UnicycleVectorEnv  # noqa: E402

#: control steps per episode: 10 s at the default control period dt * frame_skip = 0.01 s
MAX_EPISODE_STEPS = 1000

#: `spec.reward_threshold`, the return of an episode that does the task: Balance, a full
#: 1000-step episode at a mean per-step cost (tilt + effort) under 0.05 (a fall before step 950
#: cannot reach it; the committed PPO policy: 998.6); Ride, a full episode tracking the
#: command about as well as the Ride target (|v_err|, |heading_err| about 0.1 m/s, 0.1 rad):
#: RideLQR and its DAgger student reach 961, the Balance-recipe PPO policy (heading error
#: 0.41 rad, worse than never turning) 869 does not (docs/rl.md)
REWARD_THRESHOLDS = {"Balance": 950.0, "Ride": 900.0}

#: what each version changes in the defaults: v1 normalizes the actions (a changed action
#: space is a new version in gymnasium's convention; v0 keeps its N m Box)
VERSIONS = {"v0": {}, "v1": {"normalized_actions": True}}

for _task in ("Balance", "Ride"):
    for _version, _defaults in VERSIONS.items():
        _id = f"unicycle/{_task}-{_version}"
        if _id not in gymnasium.registry:
            gymnasium.register(
                id=_id,
                entry_point="unicycle.envs.single:UnicycleEnv",
                vector_entry_point="unicycle.envs.vector:UnicycleVectorEnv",
                max_episode_steps=MAX_EPISODE_STEPS,
                reward_threshold=REWARD_THRESHOLDS[_task],
                kwargs={"task": _task.lower(), **_defaults},
            )

#: RideCommands-v1: commands that change during the episode (tasks.RideCommands; actions as
#: Ride-v1). Its own name, not a Ride-v2: a different task is not a newer Ride, and gymnasium
#: would call Ride-v1 out of date (docs/changelog.md)
if "unicycle/RideCommands-v1" not in gymnasium.registry:
    gymnasium.register(
        id="unicycle/RideCommands-v1",
        entry_point="unicycle.envs.single:UnicycleEnv",
        vector_entry_point="unicycle.envs.vector:UnicycleVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
        kwargs={"task": "ride_commands", "normalized_actions": True},
    )
#: Path-v1: follow a random path (tasks.PathFollow, in the C task kernel: csrc/task_path.c)
if "unicycle/Path-v1" not in gymnasium.registry:
    gymnasium.register(
        id="unicycle/Path-v1",
        entry_point="unicycle.envs.single:UnicycleEnv",
        vector_entry_point="unicycle.envs.vector:UnicycleVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
        kwargs={"task": "path", "normalized_actions": True},
    )

# rl_zoo3.train --gym-packages unicycle: its tuned hyperparameters (unicycle/zoo.py; nothing
# is imported here unless rl-zoo3 already is)
from .. import zoo as _zoo  # noqa: E402

_zoo.install()

__all__ = ["MAX_EPISODE_STEPS", "REWARD_THRESHOLDS", "TORQUE_LIMITS", "VERSIONS", "EnvBatch",
           "UnicycleEnv", "UnicycleVectorEnv"]
