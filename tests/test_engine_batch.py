"""The batched kernel against single simulations of the same candidates."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from engine_cases import augusta_config

import hbis
from hbis.engine import GroundAcceleration
from hbis.engine.batch import BatchModel, simulate_batch
from hbis.errors import ModelError
from hbis.model import BilinearBearing, Building, CoulombSliders


def _candidates(cfg, n, rigid=False):
    rng = np.random.default_rng(3)
    b0 = cfg.building
    out = []
    for _ in range(n):
        s = np.exp(0.1 * rng.standard_normal(4))
        bearing = BilinearBearing(2116 * s[0], 600 * s[1], 40.2 * s[2], 16)
        sliders = (CoulombSliders(0.0113 * s[3], 13900.0),)
        out.append(Building(2400.0 if rigid else b0.base_mass, None if rigid else b0.superstructure,
                            (bearing,), sliders))
    return out


@pytest.mark.parametrize("rigid", [False, True])
def test_batch_rows_equal_single_simulations(rigid):
    cfg = replace(augusta_config(), duration=3.0)
    cands = _candidates(cfg, 5, rigid)
    res = simulate_batch(BatchModel.from_buildings(cands), cfg.load, cfg.dt, cfg.duration)
    assert res.ok.all()
    for k, b in enumerate(cands):
        single = hbis.simulate(replace(cfg, building=b))
        assert np.abs(res.u[k] - single.u).max() <= 1e-12
        assert np.abs(res.a_abs[k] - single.a_abs).max() <= 1e-9


def test_batch_ground_motion_equals_single():
    cfg = augusta_config()
    rng = np.random.default_rng(5)
    quake = GroundAcceleration(0.01, np.convolve(rng.standard_normal(300), np.ones(6) / 6, "same") * 2.0)
    cands = _candidates(cfg, 3)
    res = simulate_batch(BatchModel.from_buildings(cands), quake, 0.001, 3.0)
    for k, b in enumerate(cands):
        single = hbis.simulate(replace(cfg, building=b, load=quake, duration=3.0))
        assert np.abs(res.u[k] - single.u).max() <= 1e-12
        assert np.abs(res.a_abs[k] - single.a_abs).max() <= 1e-9


def test_batch_rejects_mixed_topologies():
    cfg = augusta_config()
    with pytest.raises(ModelError, match="topology"):
        BatchModel.from_buildings(_candidates(cfg, 1) + _candidates(cfg, 1, rigid=True))


def test_batch_runs_in_a_forked_child_after_its_threads_started():
    # the worker threads are made once per process; a child forked after they started has none of
    # them, so its pool must be made anew (else the child's batch would wait forever)
    import multiprocessing as mp

    cfg = replace(augusta_config(), duration=0.5)
    batch = BatchModel.from_buildings(_candidates(cfg, 4))
    parent = simulate_batch(batch, cfg.load, cfg.dt, cfg.duration, threads=2)
    queue = mp.get_context("fork").SimpleQueue()
    child = mp.get_context("fork").Process(
        target=lambda: queue.put(simulate_batch(batch, cfg.load, cfg.dt, cfg.duration, threads=2).u))
    child.start()
    child.join(timeout=60)
    if child.exitcode is None:  # hung: do not leave it behind
        child.kill()
        child.join()
    assert child.exitcode == 0
    assert np.array_equal(queue.get(), parent.u)
