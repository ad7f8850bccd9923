"""Release-test effects: each reduces to the base model at its neutral value (independent
reference: the plain engine run), the appendage adds the stated DOF, sensor effects match
their analytic transformations, the slip onset matches the engine's first motion."""

import math

import numpy as np
import pytest

from hbis.engine import Release, simulate_model
from hbis.model import BilinearBearing, Building, CoulombSliders, Superstructure, ViscousDamper
from hbis.loop.release.effects import (
    AppliedEffect,
    augmented_building,
    model_effects,
    release_library,
    sensor_effects,
    simulate_channels,
    superstructure_scale,
)

U0, DT, NS = 0.1, 0.001, 2500
LEVELS = {"u_b": ("disp", 0), "v_b": ("vel", 0), "a0": ("acc", 0), "a3": ("acc", 3)}


def _building():
    ss = Superstructure.from_modal([733.3, 589.5, 279.6], [4.1, 12.8, 19.9], [0.035, 0.07, 0.028],
                                   [[0.452, -0.713, 0.638], [0.812, -0.09, -1.026], [1.0, 1.0, 1.0]])
    return Building(797.5, ss, bearings=(BilinearBearing(2116.0, 600.0, 40.2, count=16),),
                    sliders=(CoulombSliders(157.0, 1.0),), dampers=(ViscousDamper(60.0),))


EFFECTS = {e.name: e for e in model_effects()}


@pytest.mark.parametrize("name,values", [
    ("velocity_friction", {"mu_min_ratio": 1.0, "v_ref_mps": 0.03}),
    ("breakaway_friction", {"mu_static_ratio": 1.0}),
    ("bearing_viscosity", {"zeta_b": 0.0}),
    ("second_rubber", {"fraction": 0.3, "uy_ratio": 1.0}),
])
def test_neutral_effect_reproduces_the_base_model(name, values):
    b = _building()
    aug = augmented_building(b, [AppliedEffect(EFFECTS[name], values)])
    ref = simulate_channels([b], U0, DT, NS, LEVELS)
    got = simulate_channels([aug], U0, DT, NS, LEVELS)
    for k in LEVELS:
        assert np.max(np.abs(got[k] - ref[k])) <= 1e-9 * np.max(np.abs(ref[k])), k


def test_effects_change_the_response():
    b = _building()
    ref = simulate_channels([b], U0, DT, NS, LEVELS)["u_b"]
    for name, values in (("velocity_friction", {"mu_min_ratio": 0.4, "v_ref_mps": 0.03}),
                         ("breakaway_friction", {"mu_static_ratio": 2.0}),
                         ("second_rubber", {"fraction": 0.3, "uy_ratio": 0.3}),
                         ("appendage", {"mass_ratio": 0.03, "freq_hz": 2.0, "zeta_a": 0.02})):
        got = simulate_channels([augmented_building(b, [AppliedEffect(EFFECTS[name], values)])], U0, DT, NS,
                                LEVELS)["u_b"]
        assert np.sqrt(np.mean((got - ref) ** 2)) > 1e-3 * np.sqrt(np.mean(ref**2)), name


def test_second_rubber_keeps_the_elastic_and_post_yield_stiffness():
    b = _building()
    aug = augmented_building(b, [AppliedEffect(EFFECTS["second_rubber"], {"fraction": 0.3, "uy_ratio": 2.0})])
    main, second = aug.bearings
    assert main.k0 + second.k0 == pytest.approx(b.bearings[0].k0, rel=1e-12)
    assert main.k1 + second.k1 == pytest.approx(b.bearings[0].k1, rel=1e-12)
    assert second.u_y == pytest.approx(2.0 * b.bearings[0].u_y, rel=1e-12)


def test_appendage_mass_spring_and_total_mass():
    b = _building()
    v = {"mass_ratio": 0.02, "freq_hz": 3.0, "zeta_a": 0.05}
    aug = augmented_building(b, [AppliedEffect(EFFECTS["appendage"], v)])
    m_a = 0.02 * b.total_mass
    assert aug.total_mass == pytest.approx(b.total_mass, rel=1e-12)
    assert aug.superstructure.masses[-1] == pytest.approx(m_a, rel=1e-12)
    k_a = m_a * (2 * math.pi * 3.0) ** 2
    assert aug.superstructure.K[3, 3] == pytest.approx(k_a, rel=1e-12)
    assert aug.superstructure.K[2, 3] == pytest.approx(-k_a, rel=1e-12)
    assert aug.superstructure.C[3, 3] == pytest.approx(2 * 0.05 * m_a * 2 * math.pi * 3.0, rel=1e-12)


def test_superstructure_scale_keeps_total_mass():
    b = _building()
    aug = augmented_building(b, [AppliedEffect(superstructure_scale(), {"scale": 1.2})])
    assert aug.total_mass == pytest.approx(b.total_mass, rel=1e-12)
    np.testing.assert_allclose(aug.superstructure.K, 1.2 * b.superstructure.K)


def test_sensor_lag_and_gain_are_the_analytic_transformations():
    lag, gain = (e for e in sensor_effects(["x"]))
    t = np.arange(2000) * DT
    x = np.sin(2 * np.pi * 2.0 * t)[None]
    shifted = lag.sense({"x": x}, {"lag_s": 0.01}, DT)["x"][0]
    np.testing.assert_allclose(shifted[20:], np.sin(2 * np.pi * 2.0 * (t[20:] - 0.01)), atol=1e-12)
    np.testing.assert_allclose(gain.sense({"x": x}, {"gain": 1.1}, DT)["x"], 1.1 * x)
    assert len(release_library(["x", "y"])) == len(model_effects()) + 4


@pytest.mark.parametrize("mu_static_ratio", [1.0, 1.6])
def test_slip_delay_and_push_load_match_the_engine(mu_static_ratio):
    b = augmented_building(_building(), [AppliedEffect(EFFECTS["breakaway_friction"],
                                                       {"mu_static_ratio": mu_static_ratio})])
    dt = 1e-4
    res = simulate_model(b, Release(U0, 0.02), dt, 0.02)
    first = int(np.flatnonzero(res.v[:, 0] != 0)[0])
    delay = Release(U0, 0.02).slip_delay(b)
    # the engine's first moving sample is the first or second step after the predicted onset
    assert res.time[first - 2] <= delay + 1e-12 and delay <= res.time[first] + 1e-12
    # by hand: 16 bearings on the post-yield branch (U0 = 0.1 m > u_y = 26 mm), Q + k1 U0 each,
    # plus the breakaway force mu_s N of the sliders
    assert Release(U0).push_force(b) == pytest.approx(16 * (40.2 + 600.0 * U0) + mu_static_ratio * 157.0,
                                                      rel=1e-12)


def test_batched_channels_equal_single_runs():
    b1 = _building()
    b2 = augmented_building(b1, [AppliedEffect(EFFECTS["bearing_viscosity"], {"zeta_b": 0.01})])
    both = simulate_channels([b1, b2], U0, DT, NS, LEVELS)
    for k, b in enumerate((b1, b2)):
        res = simulate_model(b, Release(U0), DT, (NS + 3) * DT)
        t = np.arange(NS) * DT + Release(U0, 0.02).slip_delay(b)
        np.testing.assert_allclose(both["u_b"][k], np.interp(t, res.time, res.u[:, 0]), rtol=0, atol=1e-9)
        np.testing.assert_allclose(both["a3"][k], np.interp(t, res.time, res.a_abs[:, 3]), rtol=0, atol=1e-7)
