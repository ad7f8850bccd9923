"""Exact rigid-block release (hbis.engine.exact_sdof) against the independent event-driven oracle
(tests/oracles/sdof_piecewise.py: numerical closed form, brentq events) and against the MLF engine."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hbis.engine import Release, simulate_model
from hbis.engine.exact_sdof import release_response
from hbis.errors import ConfigError
from hbis.engine import Release
from hbis.identify.stage1 import isolation_building
from oracles.sdof_piecewise import SdofSystem, evaluate, push_release_case, simulate

N_B = 16


def oracle(m, k0, k1, Q, muN, zeta, u0, ramp, dt, n):
    """Oracle response of the physical system sampled k·dt after its own slip onset."""
    system = SdofSystem(m=m, k0=N_B * k0, k1=N_B * k1, Q=N_B * Q, F_f0=muN, c=2 * zeta * math.sqrt(N_B * k0 * m))
    case = push_release_case(system, u0, ramp)
    sol = simulate(system, case.initial, case.load, t_end=ramp + n * dt + 0.01, dt=0.001)
    moving = [e.t for e in sol.events if e.kind.startswith("slip")]
    onset = moving[0] if moving else None
    return (evaluate(sol, (onset or 0.0) + dt * np.arange(n)) if onset is not None else None), onset, sol


CASES = {
    # m, k0, k1, Q, muN, zeta, u0, ramp  (test 9 of the twin and variations of every branch)
    "test9": (2400.0, 2116.0, 600.0, 40.2, 157.07, 0.0, 0.1011, 0.02),
    "damped": (2400.0, 2116.0, 600.0, 40.2, 157.07, 0.03, 0.1011, 0.02),
    "low_friction": (2400.0, 2116.0, 600.0, 40.2, 13.9, 0.0, 0.1011, 0.02),  # 6 direct reversals
    "overdamped": (2400.0, 2116.0, 600.0, 40.2, 157.07, 0.6, 0.1011, 0.02),  # ζ√(k0/k1) > 1 on k1
    "elastic_start": (2400.0, 2116.0, 600.0, 40.2, 60.0, 0.01, 0.02, 0.02),  # u0 < D_y = 26.5 mm
    "negative_push": (2000.0, 1800.0, 500.0, 30.0, 120.0, 0.02, -0.15, 0.05),
    "slow_release": (2400.0, 2116.0, 600.0, 40.2, 400.0, 0.05, 0.1011, 3.0),  # moves inside the ramp for > 1 s
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_matches_the_event_driven_oracle(name):
    m, k0, k1, Q, muN, zeta, u0, ramp = CASES[name]
    dt, n = 0.001, 5000
    ref, onset, sol = oracle(m, k0, k1, Q, muN, zeta, u0, ramp, dt, n)
    u, v, delay = release_response(np.array([[k0 / m, k1 / m, Q / m, muN / m, zeta]]), u0, ramp, dt, n)
    assert delay[0] == pytest.approx(onset, abs=1e-13)
    assert delay[0] == pytest.approx(Release(u0, ramp).slip_delay(isolation_building(m, k0, k1, Q, muN, zeta)),
                                     rel=1e-12)
    # both are exact: agreement to round-off of the closed forms (the oracle's brentq: 1e-15 s)
    np.testing.assert_allclose(u[0], ref.u, rtol=0, atol=1e-11)
    np.testing.assert_allclose(v[0], ref.v, rtol=0, atol=1e-10)
    if name == "slow_release":  # the motion does run inside the ramp (load phases with b1 ≠ 0)
        assert ramp - onset > 1.0


def test_block_held_by_the_sliders_does_not_move():
    # friction above the rubber force at u0: the oracle finds no slip, the block stays at u0
    m, k0, k1, Q, zeta, u0 = 2400.0, 2116.0, 600.0, 40.2, 0.0, 0.02
    muN = N_B * k0 * u0 * 1.01
    ref, onset, _ = oracle(m, k0, k1, Q, muN, zeta, u0, 0.02, 0.001, 100)
    assert onset is None
    u, v, _ = release_response(np.array([[k0 / m, k1 / m, Q / m, muN / m, zeta]]), u0, 0.02, 0.001, 100)
    assert np.all(u == u0) and np.all(v == 0)


def test_agrees_with_the_mlf_engine_at_a_small_step():
    # the engine's error at h = 0.25 ms is 7e-9 m on this case (tests/test_engine_sdof.py), and
    # its linear interpolation between steps adds h²/8·max|a| ≈ 1.2e-8 m; on the velocity the
    # interpolation across a jump of the acceleration (2μN/m = 0.13 m/s² at a reversal, yield
    # kinks) adds up to h/4·Δa ≈ 8e-6 m/s
    m, k0, k1, Q, muN, zeta, u0, ramp = CASES["damped"]
    h, dt, n = 2.5e-4, 0.001, 4000
    u, v, delay = release_response(np.array([[k0 / m, k1 / m, Q / m, muN / m, zeta]]), u0, ramp, dt, n)
    res = simulate_model(isolation_building(m, k0, k1, Q, muN, zeta), Release(u0, ramp), h, 4.1)
    t = delay[0] + dt * np.arange(n)
    np.testing.assert_allclose(u[0], np.interp(t, res.time, res.u[:, 0]), rtol=0, atol=5e-8)
    np.testing.assert_allclose(v[0], np.interp(t, res.time, res.v[:, 0]), rtol=0, atol=2e-5)


def test_batch_rows_are_independent_candidates():
    X = np.array([[k0 / 2400, 600 / 2400, 40.2 / 2400, 157.07 / 2400, z] for k0, z in ((2116, 0), (2500, 0.02))])
    u, v, d = release_response(X, 0.1011, 0.02, 0.002, 1500)
    for i in range(2):
        ui, vi, di = release_response(X[i:i + 1], 0.1011, 0.02, 0.002, 1500)
        assert np.array_equal(ui[0], u[i]) and np.array_equal(vi[0], v[i]) and di[0] == d[i]


@pytest.mark.parametrize("kwargs, word", [
    (dict(X=np.array([[1.0, 2.0, 0.1, 0.1, 0.0]])), "k0/m > k1/m"),
    (dict(X=np.array([[1.0, 0.5, 0.1, np.nan, 0.0]])), "finite"),
    (dict(X=np.ones((1, 4))), "shape"),
    (dict(u0=0.0), "u0"),
    (dict(dt=-1e-3), "dt"),
    (dict(ramp_s=-0.1), "ramp_s"),
])
def test_bad_input_is_refused(kwargs, word):
    args = dict(X=np.array([[14.1, 4.0, 0.27, 0.065, 0.0]]), u0=0.1, ramp_s=0.02, dt=0.001, n_samples=10)
    args.update(kwargs)
    with pytest.raises(ConfigError, match=word):
        release_response(**args)
