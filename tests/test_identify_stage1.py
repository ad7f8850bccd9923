"""Stage 1: rigid-superstructure isolation model (Eq 3.3), scale, time origin, fit on the twins."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hbis.engine import Release, simulate_model
from hbis.errors import ConfigError
from hbis.identify.datasets import isolation_data, load_processed
from hbis.identify.stage1 import (
    PHYSICAL_NAMES,
    IsolationFitness,
    fitness_profile,
    identify_isolation,
    ratio_space,
    isolation_building,
    isolation_response,
    per_unit_mass,
)
from hbis.model import BilinearBearing, Superstructure
from conftest import shared_path, twin09_path

N = 13_900.0
#: twin test 09 (truth.json): m 2400 t, k0 2116, k1 600 kN/m, Q 40.2 kN, mu 1.13 %
TEST9 = dict(m=2400.0, k0=2116.0, k1=600.0, Q=40.2, mu=0.0113, u0=0.1011)


def ratios(p, zeta=0.0):
    m = p["m"]
    return np.array([p["k0"] / m, p["k1"] / m, p["Q"] / m, p["mu"] * N / m, zeta])


def truth():
    """truth.json's tests: all six with ../shared, test 09 alone from the bundled copy without."""
    return json.loads(twin09_path("truth.json").read_text())["tests"]


def test_push_force_balances_loading_branch_and_friction():
    # independent reference: the twin generator's forces at release (truth.json
    # isolation_at_release: F_e of the 16 bearings, F_f = mu N, P0 = F_e + F_f)
    for tid, t in truth().items():
        p, rel = t["params"], t["scenario"]["isolation_at_release"]
        F_e = BilinearBearing(p["k0"], p["k1"], p["Q"], count=16).loading_force(p["u0"])
        assert F_e == pytest.approx(rel["F_e"], rel=1e-9), tid
        b = isolation_building(2400.0, p["k0"], p["k1"], p["Q"], p["mu_pct"] / 100 * N, 0.0)
        assert Release(p["u0"]).push_force(b) == pytest.approx(rel["F_e"] + rel["F_f"], rel=1e-9), tid
    # below the yield displacement the branch is elastic: k0 u0
    assert BilinearBearing(2000.0, 500.0, 30.0).loading_force(0.01) == pytest.approx(20.0)  # u_y = 0.02 m
    assert BilinearBearing(2000.0, 500.0, 30.0).loading_force(-0.04) == pytest.approx(-50.0)  # -(Q + k1 |u|)


def test_release_delay_is_the_engine_stick_at_release():
    # Delta t = 2 mu N / P0 * t_r; independent reference: the first moving sample of the engine
    # simulation of the same release at a 0.05 ms step
    p = TEST9
    delay = Release(p["u0"], 0.02).slip_delay(isolation_building(p["m"], p["k0"], p["k1"], p["Q"], p["mu"] * N, 0.0))
    assert delay == pytest.approx(2 * 157.07 / 1770.83 * 0.02, rel=1e-4)  # 3.547 ms
    h = 5e-5
    res = simulate_model(isolation_building(p["m"], p["k0"], p["k1"], p["Q"], p["mu"] * N, 0.0),
                         Release(p["u0"], 0.02), h, 0.006)
    first = res.time[np.flatnonzero(res.v[:, 0] != 0)[0]]
    # the engine's step-mean friction sticks through the step in which breakaway falls when the
    # mean required force is within capacity: its first moving sample is at most 2 steps late
    assert delay <= first <= delay + 2 * h


def test_response_depends_on_ratios_only():
    # scaling m, k0, k1, Q, mu N and c by one factor leaves the response unchanged: the ratio
    # model against the oracle of the physical system (independent solver, exact to round-off),
    # and against the engine at 0.25 ms (its error there 7e-9 m, plus linear interpolation
    # between steps, h²/8·max|a| ≈ 1.2e-8 m)
    from oracles.sdof_piecewise import SdofSystem, evaluate, push_release_case, simulate

    p = TEST9
    x = ratios(p, zeta=0.02)
    u, v = isolation_response(x[None], p["u0"], 0.02, 0.001, 3000)
    delay = Release(p["u0"], 0.02).slip_delay(isolation_building(1.0, *x))
    c = 2 * 0.02 * np.sqrt(16 * p["k0"] * p["m"])
    system = SdofSystem(m=p["m"], k0=16 * p["k0"], k1=16 * p["k1"], Q=16 * p["Q"], F_f0=p["mu"] * N, c=c)
    case = push_release_case(system, p["u0"], 0.02)
    ref = evaluate(simulate(system, case.initial, case.load, t_end=3.1, dt=0.001), delay + 0.001 * np.arange(3000))
    np.testing.assert_allclose(u[0, 0], ref.u, rtol=0, atol=1e-11)
    np.testing.assert_allclose(v[0, 0], ref.v, rtol=0, atol=1e-10)
    res = simulate_model(isolation_building(p["m"], p["k0"], p["k1"], p["Q"], p["mu"] * N, 0.02),
                         Release(p["u0"], 0.02), 2.5e-4, 3.1)
    t = np.arange(3000) * 0.001 + delay
    np.testing.assert_allclose(u[0, 0], np.interp(t, res.time, res.u[:, 0]), rtol=0, atol=5e-8)
    b = isolation_building(p["m"], p["k0"], p["k1"], p["Q"], p["mu"] * N, 0.02)
    assert b.dampers[0].c == pytest.approx(c)


def synthetic(x, u0=0.1011, n=2500, dt=0.002, levels=2, noise=0.0, seed=0):
    u, v = isolation_response(x[None], u0, 0.02, dt, n)
    rng = np.random.default_rng(seed)
    U = np.repeat(u[0], levels, axis=0)
    V = np.repeat(v[0], levels, axis=0)
    U = U + noise * np.std(u) * rng.standard_normal(U.shape)
    V = V + noise * np.std(v) * rng.standard_normal(V.shape)
    return U, V, dt, u0


def test_fitness_is_eq_3_6_and_walls_non_physical_candidates():
    x = ratios(TEST9)
    U, V, dt, u0 = synthetic(x)
    fit = IsolationFitness(U, V, dt, u0)
    other = x * np.array([1.02, 0.97, 1.0, 1.05, 1.0])
    bad = x.copy()
    bad[1] = bad[0] * 1.1  # k1 > k0
    f = fit(np.stack([x, other, bad]))
    assert f[0] < 1e-24
    u, v = isolation_response(other[None], u0, 0.02, dt, U.shape[1])
    by_hand = sum(np.sum((U[i] - u[0, 0]) ** 2) / np.sum(U[i] ** 2) + np.sum((V[i] - v[0, 0]) ** 2) / np.sum(V[i] ** 2)
                  for i in range(2))
    assert f[1] == pytest.approx(by_hand, rel=1e-12)
    assert f[2] >= 1e3 > 100 * f[1]


def test_identifies_a_synthetic_rigid_record_and_its_mass_from_the_push_force():
    # data from the model itself with 1 % noise: an exact-recovery check of the chain ratios -> m
    p = TEST9
    x = ratios(p)
    U, V, dt, u0 = synthetic(x, noise=0.01)
    P0 = Release(u0).push_force(isolation_building(p["m"], p["k0"], p["k1"], p["Q"], p["mu"] * N, 0.0))
    res = identify_isolation(U, V, dt, u0, push_force_kN=P0, runs=1, seed=3, scheduler=None)
    got = res.parameters.physical()
    for name in ("m", "k0", "k1", "Q", "mu"):
        assert got[name] == pytest.approx(p[name], rel=0.005), name
    # zeta (true 0) is the weak parameter: on its bound, or named as a weak direction
    assert got["zeta"] < 1e-3
    assert res.on_bound.get("zeta") == "lower" or any("zeta" in w for w in res.weak_directions)
    assert set(res.bound_sensitivity) == set(res.on_bound)
    assert res.mass_source == "push_force" and res.derived is not None
    assert res.derived.k_eff == pytest.approx(got["Q"] / u0 + got["k1"])
    # without a push force the ratios are identified and m is reported as not identifiable
    res2 = identify_isolation(U, V, dt, u0, runs=1, seed=3, scheduler=None)
    assert res2.parameters.m is None and res2.parameters.physical() is None and res2.derived is None
    np.testing.assert_allclose(res2.parameters.ratios[:4], x[:4], rtol=0.005)
    d = res2.as_dict()
    assert d["parameters"]["m"] is None and d["mass_identifiable"] is False
    # a given mass is used as is
    res3 = identify_isolation(U, V, dt, u0, mass_t=2000.0, runs=1, seed=3, scheduler=None)
    assert res3.parameters.m == 2000.0 and res3.mass_source == "given"


def test_fitness_profile_has_its_minimum_at_the_truth():
    x = ratios(TEST9)
    U, V, dt, u0 = synthetic(x, n=1500)
    fit = IsolationFitness(U, V, dt, u0)
    space = ratio_space({}, {}, {})
    grid, f = fitness_profile(fit, space, x, ("k1/m",), rel_span=0.02, n=5)
    assert np.argmin(f) == 2 and grid[2] == pytest.approx(x[1])
    g1, g2, F = fitness_profile(fit, space, x, ("muN/m", "zeta"), rel_span=0.02, n=3)
    assert F.shape == (3, 3) and np.unravel_index(np.argmin(F), F.shape) == (1, 0)


def test_bad_search_settings_are_config_errors():
    with pytest.raises(ConfigError, match="'k0': lower bound 5000.0 is not below upper bound 2000.0"):
        ratio_space({}, {"k0": 5000}, {"k0": 2000})
    with pytest.raises(ConfigError, match="start point 100.0 is outside"):
        ratio_space({"k1": 100}, {}, {})
    with pytest.raises(ConfigError, match="unknown parameter"):
        ratio_space({"kk": 1}, {}, {})
    with pytest.raises(ConfigError, match="not a number"):
        ratio_space({"m": "heavy"}, {}, {})
    with pytest.raises(ConfigError, match="must both be"):
        IsolationFitness(np.zeros((2, 10)), np.zeros((3, 10)), 0.01, 0.1)
    with pytest.raises(ConfigError, match="push force"):
        identify_isolation(np.ones((1, 10)), np.ones((1, 10)), 0.01, 0.1, push_force_kN=0.0, scheduler=None)
    space = ratio_space({}, {}, {}, mass_t=2400.0)
    assert space.lower[0] == pytest.approx(1500 / 2400) and space.upper[0] == pytest.approx(7000 / 2400)


def check_against_truth(tid, runs):
    """Stage 1 on a raw twin record processed by hbis.signal, against truth.json."""
    folder = twin09_path() if tid == "09" else shared_path("augusta-twin")
    t = truth()[tid]["params"]
    data = isolation_data(load_processed(folder, [tid])[0])
    res = identify_isolation(data.disp, data.vel, data.dt, data.u0, push_force_kN=data.push_force_kN,
                             runs=runs, seed=1, scheduler=None)
    got = res.parameters.physical()
    ref = {"m": t["m_total"], "k0": t["k0"], "k1": t["k1"], "Q": t["Q"], "mu": t["mu_pct"] / 100}
    err = {k: got[k] / ref[k] - 1 for k in ref}
    # targets: m, k1, Q, mu within 3 %, k0 within 5 %
    for k, tol in (("m", 0.03), ("k1", 0.03), ("Q", 0.03), ("mu", 0.03), ("k0", 0.05)):
        assert abs(err[k]) <= tol, (tid, k, err)
    # repeatability on the parameters (every parameter within 0.5 %, fitness within 1 %): the
    # target is >= 8/10 with 10 runs (measured, docs/identification.md); with the few runs of a
    # test, all but the first (smallest population, the one a local minimum can trap: test 10's
    # first run ends at f = 0.71 vs 0.0145) must repeat the best
    assert res.repeat.k >= runs - 1, (tid, str(res.repeat))
    xs = np.array([[p.physical()[k] for k in PHYSICAL_NAMES[:5]] for p in res.run_parameters])
    good = [i for i, r in enumerate(res.identification.runs) if r.f <= 1.01 * res.identification.best_f]
    spread = (xs[good].max(axis=0) - xs[good].min(axis=0)) / np.abs(xs[good]).mean(axis=0)
    assert np.all(spread <= 0.005), (tid, spread)
    # zeta: the twins have no viscous damper; the fit ends on its lower bound and says so
    assert res.on_bound.get("zeta") == "lower" and got["zeta"] < 1e-4
    assert set(res.on_bound) <= {"zeta"}
    return res, err


def test_twin_test09_recovers_the_truth():
    """Measured (2 runs): m +0.99 %, k0 -0.65 %, k1 -0.68 %, Q +0.46 %, mu +0.17 %; 2/2 runs agree."""
    check_against_truth("09", runs=2)


@pytest.mark.slow
@pytest.mark.parametrize("tid", ["01", "04", "10", "05", "06"])
def test_twins_recover_the_truth(tid):
    check_against_truth(tid, runs=3)


def declared_superstructure():
    ss = json.loads(twin09_path("truth.json").read_text())["declared_model"]["superstructure"]
    floors = Superstructure.from_modal(ss["masses_t_at_2400"][1:], ss["fixed_base_freq_hz"], ss["damping_ratio"],
                                       ss["mode_shapes_columns"])
    return per_unit_mass(floors, 2400.0)


def test_flexible_model_with_the_declared_superstructure():
    """The flexible (4-DOF) stage 1 on twin test 09 removes the rigid model's bias.

    Measured (1 run): m -0.24 % (the sidecar push force is -0.19 % off), k0 -0.51 %,
    k1 -0.10 %, Q -0.46 %, mu +0.39 %; Eq 3.6 error 0.00022 against the rigid model's 0.0141.
    """
    sup = declared_superstructure()
    # per unit mass: the floors are fractions of the building (twin: 1602.4 of 2400 t)
    assert sup.masses.sum() == pytest.approx(1602.4 / 2400)
    t = truth()["09"]["params"]
    data = isolation_data(load_processed(twin09_path(), ["09"])[0])
    res = identify_isolation(data.disp, data.vel, data.dt, data.u0, push_force_kN=data.push_force_kN, runs=1,
                             seed=1, scheduler=None, superstructure=sup)
    got = res.parameters.physical()
    ref = {"m": t["m_total"], "k0": t["k0"], "k1": t["k1"], "Q": t["Q"], "mu": t["mu_pct"] / 100}
    for k in ref:
        assert got[k] == pytest.approx(ref[k], rel=0.01), k
    assert res.model == "flexible" and res.identification.best_f < 0.001
    assert len(res.nrmse_vel) == 4 and max(res.nrmse_vel) < 1.5
    with pytest.raises(ConfigError, match="per unit building mass"):
        IsolationFitness(data.disp, data.vel, data.dt, data.u0, superstructure=sup.scaled(2400.0))
    with pytest.raises(ConfigError, match="must exceed the floor masses"):
        per_unit_mass(sup.scaled(2400.0), 1000.0)
