"""Augusta test 9 (4 DOF) against the independent event-driven reference
``../shared/data/reference/test09_free.npz`` and the truth file."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import shared_path, twin09_path
from engine_cases import order, augusta_config

import hbis

STEPS = (0.004, 0.002, 0.001, 0.0005, 0.00025)


@pytest.fixture(scope="module")
def ref():
    return np.load(shared_path("reference", "test09_free.npz"))


@pytest.fixture(scope="module")
def res1ms():
    return hbis.simulate(augusta_config(), dt=0.001, duration=6.0)


def _error(res, ref):
    step = int(round(res.dt / 1e-3)) if res.dt >= 1e-3 else 1
    sub = int(round(1e-3 / res.dt)) if res.dt < 1e-3 else 1
    return np.abs(res.u[::sub] - ref["u"][::step]).max(axis=0)


def test_displacement_within_0_01_mm_every_dof(res1ms, ref):
    err = _error(res1ms, ref)
    print("max |u - u_ref| per DOF (mm):", err * 1e3)
    assert err.max() <= 1e-5


def test_residual_within_0_001_mm(res1ms, ref):
    assert np.abs(res1ms.u[-1] - ref["u"][-1]).max() <= 1e-6


def test_five_stick_phases_with_zero_velocity_and_acceleration(res1ms, ref):
    phases = res1ms.stick_phases()
    ref_stuck = np.abs(ref["v"][:, 0]) == 0.0
    ref_phases = np.count_nonzero(np.diff(np.concatenate([[0], ref_stuck.astype(int), [0]])) == 1)
    assert len(phases) == ref_phases == 5
    stuck = res1ms.stick[:, 0]
    assert np.all(res1ms.v[stuck, 0] == 0.0)
    assert np.all(res1ms.a[stuck, 0] == 0.0)
    # no alternation of the friction force during stick (no micro-slips): it
    # follows the reference's required force
    both = stuck & ref_stuck
    assert both.sum() >= 0.95 * stuck.sum()
    dev = np.abs(res1ms.F_f[both, 0] - ref["F_f"][both])
    print("stick friction deviation from reference (kN): max", dev.max())
    assert dev.max() <= 0.01 * 157.07


def test_convergence_order_about_two(ref):
    cfg = augusta_config()
    errs = np.array([_error(hbis.simulate(cfg, dt=h), ref).max() for h in STEPS])
    p = order(errs, STEPS)
    print("errors (mm):", dict(zip(STEPS, errs * 1e3)), "orders:", p)
    assert np.all(errs[1:] < errs[:-1])
    assert 1.6 <= np.median(p) <= 3.0


def test_energy_balance_closes_and_falls_as_h2():
    cfg = augusta_config()
    e = [hbis.simulate(cfg, dt=h).energy_balance_error for h in (0.002, 0.001, 0.0005)]
    print("energy balance errors at 2, 1, 0.5 ms:", e)
    assert e[1] <= 1e-5
    p = order(e, (0.002, 0.001, 0.0005))
    assert np.all(p >= 1.5)


def test_dissipated_energies_match_truth(res1ms):
    truth = json.loads(twin09_path("truth.json").read_text())
    final = truth["tests"]["09"]["true_response"]["energy_final_kNm"]
    e = res1ms.energy
    assert e.plastic_rubber[-1] == pytest.approx(final["E_hyst"], rel=5e-3)
    assert e.friction[-1] == pytest.approx(final["E_fric"], rel=5e-3)
    assert e.viscous[-1] == pytest.approx(final["E_visc"], rel=2e-2)
    assert e.input[0] == pytest.approx(truth["tests"]["09"]["true_response"]["energy_initial_kNm"], rel=1e-3)


def test_sanity_against_thesis_sec_4_7_2(res1ms):
    from hbis.cli.simulate import reversal_times

    # one cycle of motion, base at rest with about 1.6 cm residual, period near 1.95 s
    assert res1ms.u[-1, 0] == pytest.approx(0.016, abs=0.001)
    rev = reversal_times(res1ms)
    assert rev[1] == pytest.approx(1.95, rel=0.03)
    assert res1ms.stick[-1, 0] and res1ms.stick_phases()[-1][0] < 3.0
