"""Time stepping of the mixed Lagrangian formulation (MLF) on interchangeable backends."""

from hbis.engine.backends import available_backends, get_backend
from hbis.engine.energy import EnergyTerms
from hbis.engine.loads import ForceHistory, GroundAcceleration, Release
from hbis.engine.simulate import SimulationResult, simulate_model

__all__ = [
    "EnergyTerms",
    "ForceHistory",
    "GroundAcceleration",
    "Release",
    "SimulationResult",
    "available_backends",
    "get_backend",
    "simulate_model",
]
