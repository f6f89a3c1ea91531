"""The optional dependencies' versions, checked without importing them.

`import unicycle` must work whatever gymnasium is installed (0.29.x is pinned by several RL
libraries): the envs are registered only with a gymnasium that has what they use
(`gymnasium.vector.AutoresetMode`, the 1.x vector API), otherwise one warning says so.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import re

#: the oldest gymnasium the envs support (the `envs`/`rl` extras require it)
GYMNASIUM_MIN = (1, 1)
PLOT_HINT = 'pip install "unicycle[plot]"'


class GymnasiumVersionWarning(UserWarning):
    """The installed gymnasium is older than `GYMNASIUM_MIN`: the envs are not registered."""


def gymnasium_version() -> str | None:
    """The installed gymnasium's version string, or None when it is not installed."""
    if importlib.util.find_spec("gymnasium") is None:
        return None
    try:
        return importlib.metadata.version("gymnasium")
    except importlib.metadata.PackageNotFoundError:  # a source tree on sys.path
        import gymnasium

        return getattr(gymnasium, "__version__", "0")


def version_tuple(version: str) -> tuple[int, ...]:
    return tuple(int(p) for p in re.findall(r"\d+", version)[:2])


def gymnasium_too_old_message(version: str) -> str:
    need = ".".join(map(str, GYMNASIUM_MIN))
    return (f"unicycle's gymnasium environments need gymnasium >= {need}, found {version}: "
            f"they are not registered (Model, Batch and simulate work). "
            f'To use them: pip install "gymnasium>={need}"')


def gymnasium_supported(version: str | None) -> bool:
    return version is not None and version_tuple(version) >= GYMNASIUM_MIN


def matplotlib_missing() -> bool:
    try:
        return importlib.util.find_spec("matplotlib") is None
    except ValueError:  # sys.modules["matplotlib"] is None: blocked
        return True
