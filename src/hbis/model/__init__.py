"""Building description: superstructure, isolation devices and global assembly."""

from hbis.model.assembly import Assembly, Building, FrictionGroups, RubberGroups
from hbis.model.devices import BilinearBearing, CoulombSliders, VelocityDependentSliders, ViscousDamper
from hbis.model.superstructure import Superstructure

__all__ = [
    "Assembly",
    "BilinearBearing",
    "Building",
    "CoulombSliders",
    "FrictionGroups",
    "RubberGroups",
    "Superstructure",
    "VelocityDependentSliders",
    "ViscousDamper",
]
