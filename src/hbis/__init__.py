"""hbis — simulation and identification of hybrid base-isolated buildings.

Layers (bottom to top): :mod:`hbis.model` (building description),
:mod:`hbis.engine` (MLF time stepping on interchangeable QP backends),
:mod:`hbis.signal` (record processing), :mod:`hbis.identify` (CMA-ES
identification), :mod:`hbis.loop` (residual diagnosis), :mod:`hbis.earthquake`.
Units are SI with structural units throughout: kN, m, s, t.

The names below are imported when first read, so that ``import hbis`` and
``hbis --help`` load neither the compiled engine (numba) nor the QP backends.
"""

from __future__ import annotations

from hbis._lazy import exports

__version__ = "0.1.0"

#: Public name -> the module that defines it (imported when the name is first read).
_LAZY = {
    "Config": "hbis.config",
    "load_config": "hbis.config",
    "simulate": "hbis.engine.timeloop",
    "available_backends": "hbis.engine.backends",
    "HbisError": "hbis.errors",
}

__all__ = [
    "Config",
    "HbisError",
    "available_backends",
    "load_config",
    "simulate",
    "__version__",
]

__getattr__, __dir__ = exports(__name__, _LAZY)
