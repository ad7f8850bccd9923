"""Stiffening springs (the large-strain stiffening of rubber): the engine's explicit force against
an independent ODE solution, its push load and energy, batch and single runs, and the config
schema that carries it."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hbis.config import config_toml, parse_config
from hbis.engine import GroundAcceleration, Release, simulate, simulate_model
from hbis.engine.batch import BatchModel, simulate_batch
from hbis.errors import ConfigError, ModelError
from hbis.model import BilinearBearing, Building, CoulombSliders, StiffeningSpring, Superstructure
from hbis.model.devices import stiffening_energy, stiffening_force

M_T, K_KN, U0, RAMP = 100.0, 4000.0, 0.15, 0.02


def _sdof(exponent: float) -> tuple[Building, StiffeningSpring]:
    # an elastic bearing (its strength never reached) beside two stiffening springs
    spring = StiffeningSpring(3000.0, 0.05, exponent, count=2)
    return Building(M_T, None, (BilinearBearing(K_KN, 0.5 * K_KN, 1e6),), springs=(spring,)), spring


def _ode_error(exponent: float, dt: float) -> float:
    """Largest displacement error of the engine's release, relative to u0, against solve_ivp of
    m ü = P(t) − k u − F_s(u) (the push load released linearly over RAMP)."""
    building, spring = _sdof(exponent)
    res = simulate_model(building, Release(U0, RAMP), dt, 3.0)
    p0 = K_KN * U0 + float(spring.force(U0))

    def rhs(t, y):
        return [y[1], (p0 * max(1 - t / RAMP, 0.0) - K_KN * y[0] - float(spring.force(y[0]))) / M_T]

    ref = solve_ivp(rhs, (0.0, 3.0), [U0, 0.0], t_eval=res.time, rtol=1e-11, atol=1e-13, max_step=1e-3)
    return float(np.max(np.abs(res.u[:, 0] - ref.y[0]))) / U0


@pytest.mark.parametrize("exponent", [2.0, 3.0])
def test_stiffening_release_converges_to_the_ode_solution_at_second_order(exponent):
    # measured (docs/engine.md, Stiffening springs): 2.3e-4 and 1.2e-3 of u0 at 2.5 ms, a quarter
    # of that at 1.25 ms; the bounds leave a factor 2 on the error and ask an order above 1.5
    coarse, fine = _ode_error(exponent, 0.0025), _ode_error(exponent, 0.00125)
    assert coarse < {2.0: 5e-4, 3.0: 2.5e-3}[exponent]
    assert fine < coarse / 2**1.5


def test_stiffening_force_law():
    s = StiffeningSpring(300.0, 0.2, 2.0, count=4)
    # nothing up to the onset, then count·k·u_s·(|u|/u_s − 1)^n with the sign of u
    assert s.force(0.2) == 0.0 and s.force(-0.1) == 0.0
    assert s.force(0.3) == pytest.approx(4 * 300.0 * 0.2 * 0.5**2)
    assert s.force(-0.4) == pytest.approx(-4 * 300.0 * 0.2)
    # its energy is the integral of the force: central differences of it give the force to 1e-7
    # (off the onset, where the trilinear backbone's slope jumps)
    u, h = np.linspace(-0.5, 0.5, 41) + 0.0013, 1e-6
    for n in (1.0, 2.0, 3.5):
        slope = (stiffening_energy(u + h, 300.0, 0.2, n) - stiffening_energy(u - h, 300.0, 0.2, n)) / (2 * h)
        np.testing.assert_allclose(slope, stiffening_force(u, 300.0, 0.2, n), rtol=0, atol=1e-7 * 300.0)
    for bad in ({"k": -1.0, "u_s_m": 0.1}, {"k": 1.0, "u_s_m": 0.0}, {"k": 1.0, "u_s_m": 0.1, "exponent": 0.5}):
        with pytest.raises(ModelError):
            StiffeningSpring(**bad)


def _building() -> Building:
    ss = Superstructure.from_modal([300.0, 200.0], [3.0, 8.0], [0.03, 0.04], [[0.5, -1.0], [1.0, 1.0]])
    return Building(400.0, ss, (BilinearBearing(2000.0, 500.0, 30.0, count=4),), (CoulombSliders(0.01, 3000.0),),
                    springs=(StiffeningSpring(800.0, 0.06, 2.0, count=4),))


def test_the_push_holds_the_springs_and_the_release_starts_at_rest():
    b = _building()
    release = Release(0.12)
    # rubber on its yield branch (u0 above u_y = 0.02 m), springs at 0.12 m, friction at μN
    rubber = 4 * (30.0 + 500.0 * 0.12)
    springs = 4 * 800.0 * 0.06 * (0.12 / 0.06 - 1) ** 2
    assert release.push_force(b) == pytest.approx(rubber + springs + 0.01 * 3000.0, rel=1e-12)
    res = simulate_model(b, release, 0.002, 4.0)
    assert np.max(np.abs(res.a[0])) < 1e-9
    # elastic springs: the balance closes to the explicit force's error (5.6e-4 of the input for
    # the SDOF at 5 ms, smaller at finer steps)
    assert res.energy_balance_error < 1e-3


@pytest.mark.parametrize("load", [Release(0.12), GroundAcceleration(0.01, 3.0 * np.sin(np.linspace(0, 40, 400)))])
def test_batch_rows_with_springs_equal_single_simulations(load):
    b = _building()
    single = simulate_model(b, load, 0.002, 3.0)
    batch = simulate_batch(BatchModel.from_buildings([b, b]), load, 0.002, 3.0)
    assert np.max(np.abs(single.u[:, 0])) > 0.06  # the springs engage
    for row in range(2):
        assert np.allclose(batch.u[row], single.u, rtol=0, atol=1e-12)


def test_a_batch_refuses_springs_on_other_dofs():
    b = _building()
    other = Building(b.base_mass, b.superstructure, b.bearings, b.sliders,
                     springs=(StiffeningSpring(800.0, 0.06, 2.0, count=4, dof=1),))
    with pytest.raises(ModelError, match="another topology"):
        BatchModel.from_buildings([b, other])


def test_springs_round_trip_through_the_config_schema():
    b = _building()
    text = config_toml(b, Release(0.12), 0.002, 3.0)
    cfg = parse_config(tomllib.loads(text))
    assert cfg.building.springs == b.springs
    assert np.array_equal(simulate(cfg).u, simulate_model(b, Release(0.12), 0.002, 3.0).u)
    bad = text.replace("exponent = 2.0", "exponent = 5.0")
    with pytest.raises(ConfigError, match=r"\[\[model.stiffening\]\] #1.*exponent"):
        parse_config(tomllib.loads(bad))
