"""unicycle: Sheng & Yamafuji's robot unicycle (1995) with an exact C core.

>>> import unicycle
>>> m = unicycle.Model()
>>> q = m.assemble(beta=0.01, gamma=0.01, alpha=0.01)
"""

from .batch import Batch
from .control import Callback, Linear, Pattern1, Pattern2
from .model import ACTUATORS, COORDS, FREE, IDX, Model
from .mpc import MPC
from .params import Params
from .plan import PlanError, Planner, plan
from .simulate import simulate
from .trajectory import Trajectory

__all__ = ["ACTUATORS", "Batch", "COORDS", "FREE", "IDX", "Callback", "Linear", "MPC",
           "Model", "Params", "PlanError", "Planner", "Pattern1", "Pattern2", "Trajectory", "plan",
           "simulate"]
__version__ = "0.1.0"

if __import__("importlib.util").util.find_spec("gymnasium") is not None:
    from . import envs  # noqa: F401  (registers the gymnasium ids; optional dependency)
