"""The set-up kept between calls and the result fields computed when read."""

from __future__ import annotations

import dataclasses
import gc

import numpy as np
import pytest
from engine_cases import augusta_config

import hbis
from hbis.engine import GroundAcceleration
from hbis.engine import timeloop as simulate
from hbis.engine.energy import energy_terms
from hbis.model import BilinearBearing, Building, CoulombSliders


def test_repeated_calls_give_equal_results_in_their_own_arrays():
    cfg = augusta_config()
    first, second = hbis.simulate(cfg, duration=1.0), hbis.simulate(cfg, duration=1.0)
    for name in ("time", "u", "v", "a", "F_e", "F_f"):
        assert np.array_equal(getattr(first, name), getattr(second, name)), name
    first.u[:] = 0.0
    first.time[:] = 0.0
    third = hbis.simulate(cfg, duration=1.0)
    assert np.array_equal(third.u, second.u) and np.array_equal(third.time, second.time)


def test_set_up_follows_the_objects_not_stale_entries():
    def rigid(mu):
        return Building(2400.0, None, (BilinearBearing(33856.0, 9600.0, 643.2),), (CoulombSliders(mu, 13900.0),))

    load = hbis.engine.Release(0.1011, 0.02)
    low, high = (simulate.simulate_model(rigid(mu), load, 0.001, 2.0) for mu in (0.005, 0.02))
    assert np.abs(low.u - high.u).max() > 1e-3
    n = len(simulate._MODELS._entries)
    building = rigid(0.01)
    simulate.simulate_model(building, load, 0.001, 2.0)
    assert len(simulate._MODELS._entries) == n + 1
    del building
    gc.collect()
    assert len(simulate._MODELS._entries) == n


def test_fields_computed_when_read_match_their_definitions():
    cfg = augusta_config()
    rng = np.random.default_rng(3)
    quake = GroundAcceleration(0.01, rng.standard_normal(300))
    res = hbis.simulate(cfg, load=quake, duration=3.0)
    ug = quake.ground_acceleration(res.time)
    assert np.array_equal(res.a_abs, res.a + ug[:, None])
    asm = cfg.building.assemble()
    stick = (res.v[:, [0]] == 0.0) & (np.abs(res.F_f) < asm.friction.F_static)
    assert np.array_equal(res.stick, stick)
    P = quake.forces(asm, res.time)
    # the step's friction capacity (F_f0, or at a reversal inside a split step the mean
    # that makes Fcap·|Δu| the sub-steps' work) is kept with the result for this
    e = energy_terms(asm, P, res.u, res.v, res.F_e, res.F_h, res.u_p, res._F_cap)
    for name in ("kinetic", "friction", "plastic_rubber", "input", "balance_error"):
        assert np.array_equal(getattr(res.energy, name), getattr(e, name)), name
    assert res.energy is res.energy  # computed once
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.u = None
