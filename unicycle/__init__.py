"""unicycle: Sheng & Yamafuji's robot unicycle (1995) with an exact C core.

>>> import unicycle
>>> m = unicycle.Model()
>>> q = m.assemble(beta=0.01, gamma=0.01, alpha=0.01)
"""

try:
    from . import _core  # noqa: F401  (the C extension: first, so a missing build says so)
except ImportError as _e:
    import os as _os

    _here = _os.path.dirname(_os.path.abspath(__file__))
    if any(f.startswith("_core.") for f in _os.listdir(_here)):
        raise
    raise ImportError(
        f"unicycle's C extension (_core) is not built in {_here}: this is an unbuilt source "
        f"tree, imported because it comes first on sys.path (e.g. the working directory). "
        f"Build it in place (python setup.py build_ext --inplace), or run from another "
        f"directory to use the installed unicycle") from _e

# unicycle.linearize.lqr_controller and unicycle.paths.Circle(...) after `import unicycle`
from . import linearize, paths  # noqa: F401,E402
from ._core import build_info
from .batch import Batch
from .control import Callback, Linear, Pattern1, Pattern2
from .model import ACTUATORS, COORDS, FREE, IDX, Model
from .mpc import MPC
from .params import Params
from .planning import PlanError, Planner, plan
from .simulation import simulate
from .trajectory import Trajectory

__all__ = ["ACTUATORS", "Batch", "COORDS", "FREE", "IDX", "Callback", "Linear", "MPC",
           "Model", "Params", "PlanError", "Planner", "Pattern1", "Pattern2", "Trajectory",
           "build_info", "plan", "simulate"]
__version__ = "0.1.0"


def _register_envs():
    """Registers the gymnasium ids when a supported gymnasium is installed (optional
    dependency); an older one gives one `GymnasiumVersionWarning` and no envs."""
    from . import _compat

    version = _compat.gymnasium_version()
    if version is None:
        return
    if not _compat.gymnasium_supported(version):
        import warnings

        warnings.warn(_compat.gymnasium_too_old_message(version),
                      _compat.GymnasiumVersionWarning, stacklevel=2)
        return
    from . import envs  # noqa: F401


_register_envs()
