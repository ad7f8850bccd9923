"""hbis — simulation and identification of hybrid base-isolated buildings.

Layers (bottom to top): :mod:`hbis.model` (building description),
:mod:`hbis.engine` (MLF time stepping on interchangeable QP backends),
:mod:`hbis.signal` (record processing), :mod:`hbis.identify` (CMA-ES
identification), :mod:`hbis.loop` (residual diagnosis), :mod:`hbis.earthquake`.
Units are SI with structural units throughout: kN, m, s, t.
"""

from hbis.config import Config, load_config, simulate
from hbis.engine import available_backends
from hbis.errors import HbisError

__version__ = "0.1.0"

__all__ = ["Config", "HbisError", "available_backends", "load_config", "simulate", "__version__"]
