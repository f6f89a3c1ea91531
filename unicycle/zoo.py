"""rl-zoo3 (`python -m rl_zoo3.train`): the tuned hyperparameters of the unicycle ids.

rl-zoo3 reads its hyperparameters from one yaml file per algorithm, by default the one inside
the rl_zoo3 package, and falls back to its "default" entry (1 env, no normalization) for an
id it does not know: it has no plug-in point for a third-party package. So

    python -m rl_zoo3.train --algo ppo --env unicycle/Ride-v1 --gym-packages unicycle

would train on the zoo's defaults. `--gym-packages unicycle` imports unicycle inside
rl_zoo3.train, before the experiment reads its file; `install()` (called then by the env
registration, only when rl-zoo3 is already imported: `import unicycle` never imports it)
makes that read take this package's `hyperparams/<algo>.yml` for the `unicycle/...` ids it
holds, when the zoo's own file is the one in use and does not name the id. An explicit
`--conf-file` is left alone, and so are all other ids. The same file also works the zoo's
plain way: `--conf-file <path of hyperparams/ppo.yml>` (`config_path("ppo")`). Code that
imports unicycle before rl-zoo3 and drives `ExperimentManager` itself calls `install()`.
"""

from __future__ import annotations

import os
import sys

HYPERPARAMS = os.path.join(os.path.dirname(__file__), "hyperparams")


def config_path(algo):
    """The yaml file of `algo` ("ppo") shipped here, or None."""
    path = os.path.join(HYPERPARAMS, f"{algo}.yml")
    return path if os.path.isfile(path) else None


def _ours(algo, env_id):
    path = config_path(algo)
    if path is None or not str(env_id).startswith("unicycle/"):
        return None
    import yaml

    with open(path) as f:
        table = yaml.safe_load(f)
    return path if env_id in table else None


def install():
    """Points an imported rl-zoo3's `ExperimentManager` at these hyperparameters (see the
    module docstring); a no-op when rl_zoo3.exp_manager is not imported, or already done."""
    mod = sys.modules.get("rl_zoo3.exp_manager")
    manager = getattr(mod, "ExperimentManager", None)
    read = getattr(manager, "read_hyperparameters", None)
    if read is None or getattr(read, "_unicycle", False):
        return
    default_dir = os.path.join(os.path.dirname(mod.__file__), "hyperparams")
    default_dir_up = os.path.join(os.path.dirname(os.path.dirname(mod.__file__)), "hyperparams")

    def read_hyperparameters(self):
        config = os.path.abspath(str(self.config))
        zoo_default = os.path.dirname(config) in (default_dir, default_dir_up)
        gym_id = getattr(getattr(self, "env_name", None), "gym_id", None)
        if zoo_default and gym_id is not None:
            ours = _ours(self.algo, gym_id)
            if ours is not None and not _zoo_has(config, gym_id):
                self.config = ours
        return read(self)

    read_hyperparameters._unicycle = True
    read_hyperparameters.__doc__ = read.__doc__
    manager.read_hyperparameters = read_hyperparameters


def _zoo_has(config, env_id):
    """Whether the zoo's own file has an entry for the id (it would then win)."""
    if not os.path.isfile(config):
        return False
    import yaml

    with open(config) as f:
        return env_id in (yaml.safe_load(f) or {})
