"""Building description: superstructure, isolation devices, global assembly and the loads."""

from hbis.model.assembly import Assembly, Building, FrictionGroups, RubberGroups
from hbis.model.devices import (BilinearBearing, CoulombSliders, StiffeningSpring, VelocityDependentSliders,
                                ViscousDamper)
from hbis.model.loads import ForceHistory, GroundAcceleration, InitialState, Release
from hbis.model.superstructure import Superstructure

__all__ = [
    "Assembly",
    "BilinearBearing",
    "Building",
    "CoulombSliders",
    "ForceHistory",
    "FrictionGroups",
    "GroundAcceleration",
    "InitialState",
    "Release",
    "RubberGroups",
    "StiffeningSpring",
    "Superstructure",
    "VelocityDependentSliders",
    "ViscousDamper",
]
