"""unicycle: Sheng & Yamafuji's robot unicycle (1995) with an exact C core.

>>> import unicycle
>>> m = unicycle.Model()
>>> q = m.assemble(beta=0.01, gamma=0.01, alpha=0.01)
"""

from .batch import Batch
from .model import ACTUATORS, COORDS, FREE, IDX, Model
from .params import Params

__all__ = ["ACTUATORS", "Batch", "COORDS", "FREE", "IDX", "Model", "Params"]
__version__ = "0.1.0"
