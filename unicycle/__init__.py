"""unicycle: Sheng & Yamafuji's robot unicycle (1995) with an exact C core.

>>> import unicycle
>>> m = unicycle.Model()
>>> q = m.assemble(beta=0.01, gamma=0.01, alpha=0.01)
"""

from .model import ACTUATORS, COORDS, FREE, IDX, Model
from .params import Params

__all__ = ["ACTUATORS", "COORDS", "FREE", "IDX", "Model", "Params"]
__version__ = "0.1.0"

if __import__("importlib.util").util.find_spec("gymnasium") is not None:
    from . import envs  # noqa: F401  (registers the gymnasium ids; optional dependency)
