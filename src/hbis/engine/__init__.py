"""Time stepping of the mixed Lagrangian formulation (MLF) on interchangeable backends.

The names below are imported when first read: the loads (model-layer descriptions, defined
in :mod:`hbis.model.loads`) need numpy only, while the time loop and the backends compile
numba kernels and import the QP solvers.

:func:`simulate` (``hbis.simulate``) is the one entry point: a building with its load, time
step and duration, or a parsed config; :func:`simulate_model` is the time loop it runs.
The time loop lives in :mod:`hbis.engine.timeloop` (not ``simulate``, the function's name).
"""

from __future__ import annotations

from hbis._lazy import exports

#: Public name -> the module that defines it (imported when the name is first read).
_LAZY = {
    "available_backends": "hbis.engine.backends",
    "get_backend": "hbis.engine.backends",
    "EnergyTerms": "hbis.engine.energy",
    "ForceHistory": "hbis.model.loads",
    "GroundAcceleration": "hbis.model.loads",
    "Release": "hbis.model.loads",
    "SimulationResult": "hbis.engine.timeloop",
    "simulate": "hbis.engine.timeloop",
    "simulate_model": "hbis.engine.timeloop",
}

__all__ = [
    "EnergyTerms",
    "ForceHistory",
    "GroundAcceleration",
    "Release",
    "SimulationResult",
    "available_backends",
    "get_backend",
    "simulate",
    "simulate_model",
]

__getattr__, __dir__ = exports(__name__, _LAZY)
