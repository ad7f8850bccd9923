"""Models shared by the engine tests (the Augusta building of Table 4.3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import hbis
from hbis.model import BilinearBearing, Building, CoulombSliders, ViscousDamper

ROOT = Path(__file__).resolve().parents[1]
TEST9 = ROOT / "examples" / "augusta_test9.toml"


def augusta_config():
    """The configured Augusta test-9 model."""
    return hbis.load_config(TEST9)


def rigid_building(system) -> Building:
    """The one-DOF model of Eq 3.3 with the lumped parameters of an oracle
    ``SdofSystem`` (one lumped bearing, one lumped slider group, a damper)."""
    bearings = (BilinearBearing(system.k0, system.k1, system.Q),) if system.Q > 0 or system.k1 > 0 else ()
    sliders = (CoulombSliders(1.0, system.F_f0),) if system.F_f0 > 0 else ()
    dampers = (ViscousDamper(system.c),) if system.c > 0 else ()
    return Building(system.m, None, bearings, sliders, dampers)


def order(errors, steps) -> np.ndarray:
    """Observed orders log(e_i/e_{i+1}) / log(h_i/h_{i+1})."""
    e, h = np.asarray(errors), np.asarray(steps)
    return np.log(e[:-1] / e[1:]) / np.log(h[:-1] / h[1:])
