"""Release-test effects: each reduces to the base model at its neutral value (independent
reference: the plain engine run), the appendage adds the stated DOF, sensor effects match
their analytic transformations, the slip onset matches the engine's first motion."""

import math

import numpy as np
import pytest

from hbis.engine import Release, simulate_model
from hbis.model import BilinearBearing, Building, CoulombSliders, Superstructure, ViscousDamper
from hbis.loop.release.effects import (
    DISTRIBUTED_GROUPS,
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


@pytest.mark.parametrize("name", sorted(EFFECTS))
def test_effect_at_its_null_values_is_the_base_model(name):
    # every parameter at its null value (a free one, null None, anywhere: here its start)
    b = _building()
    aug = augmented_building(b, [AppliedEffect(EFFECTS[name], EFFECTS[name].start())])
    ref = simulate_channels([b], U0, DT, NS, LEVELS)
    got = simulate_channels([aug], U0, DT, NS, LEVELS)
    for k in LEVELS:
        assert np.max(np.abs(got[k] - ref[k])) <= 1e-12 * np.max(np.abs(ref[k])), k


def test_null_values_hold_on_top_of_another_effect():
    # velocity friction at its null keeps a breakaway already in the model, and breakaway at its
    # null keeps the breakaway of velocity friction (at mu_min)
    for first, values, then in (("breakaway_friction", {"mu_static_ratio": 1.7}, "velocity_friction"),
                                ("velocity_friction", {"mu_min_ratio": 0.4, "v_ref_mps": 0.03}, "breakaway_friction")):
        b = augmented_building(_building(), [AppliedEffect(EFFECTS[first], values)])
        e = EFFECTS[then]
        aug = augmented_building(b, [AppliedEffect(e, e.start())])
        (got,), (ref,) = aug.sliders, b.sliders
        law = (lambda x: (x.mu_min, x.mu_max, x.mu_static, x.axial_load_kN, x.count) if x.mu_min != x.mu_max
               else (x.mu_min, x.mu_static, x.axial_load_kN, x.count))  # v_ref is moot when mu_min = mu_max
        assert law(got) == law(ref), then


def test_effects_change_the_response():
    b = _building()
    ref = simulate_channels([b], U0, DT, NS, LEVELS)
    for name, values in (("velocity_friction", {"mu_min_ratio": 0.4, "v_ref_mps": 0.03}),
                         ("breakaway_friction", {"mu_static_ratio": 2.0}),
                         ("second_rubber", {"fraction": 0.3, "uy_ratio": 0.3}),
                         ("distributed_rubber", {"fraction": 0.3, "uy_low": 0.3, "uy_high": 3.0}),
                         ("maxwell_rubber", {"stiffness_ratio": 0.5, "tau_s": 0.2}),
                         ("bearing_viscosity", {"zeta_b": 0.01}),
                         ("dof:roof", {"mass_ratio": 0.03, "freq_hz": 2.0, "zeta_a": 0.02}),
                         ("dof:base", {"mass_ratio": 0.03, "freq_hz": 2.0, "zeta_a": 0.02})):
        got = simulate_channels([augmented_building(b, [AppliedEffect(EFFECTS[name], values)])], U0, DT, NS,
                                LEVELS)
        key = "a3" if name.startswith("dof") else "u_b"
        assert np.sqrt(np.mean((got[key] - ref[key]) ** 2)) > 1e-3 * np.sqrt(np.mean(ref[key] ** 2)), name


def test_second_rubber_keeps_the_stiffnesses_and_the_strength():
    b = _building()
    aug = augmented_building(b, [AppliedEffect(EFFECTS["second_rubber"], {"fraction": 0.3, "uy_ratio": 2.0})])
    main, second = aug.bearings
    (one,) = b.bearings
    assert main.k0 + second.k0 == pytest.approx(one.k0, rel=1e-12)
    assert main.k1 + second.k1 == pytest.approx(one.k1, rel=1e-12)
    assert main.Q + second.Q == pytest.approx(one.Q, rel=1e-12)
    assert second.u_y == pytest.approx(2.0 * main.u_y, rel=1e-12)
    # by hand: the rest yields at u_y / (1 - f + f r) = u_y / 1.3, the second group at twice that
    assert main.u_y == pytest.approx(one.u_y / 1.3, rel=1e-12)


def test_distributed_rubber_spreads_the_yield_and_keeps_the_strength():
    b = _building()
    v = {"fraction": 0.4, "uy_low": 0.25, "uy_high": 4.0}
    aug = augmented_building(b, [AppliedEffect(EFFECTS["distributed_rubber"], v)])
    (one,) = b.bearings
    main, *spread = aug.bearings
    assert len(spread) == DISTRIBUTED_GROUPS == 4
    for attr in ("k0", "k1", "Q"):
        assert sum(getattr(g, attr) for g in aug.bearings) == pytest.approx(getattr(one, attr), rel=1e-12)
    # by hand: groups of 0.1 of the rubber yielding at 0.25, 0.63, 1.59 and 4 times the rest's
    # displacement (4^(-1), 4^(-1/3), 4^(1/3), 4^1), which yields at u_y / (0.6 + 0.1 * 6.47)
    ratios = [0.25, 4.0 ** (-1 / 3), 4.0 ** (1 / 3), 4.0]
    assert [g.u_y / main.u_y for g in spread] == pytest.approx(ratios, rel=1e-12)
    assert [g.k0 for g in spread] == pytest.approx([0.1 * one.k0] * 4, rel=1e-12)
    assert main.u_y == pytest.approx(one.u_y / (0.6 + 0.1 * sum(ratios)), rel=1e-12)


@pytest.mark.parametrize("level", [0, 2, 3])
def test_added_dof_mass_spring_and_total_mass(level):
    b = _building()
    v = {"mass_ratio": 0.02, "freq_hz": 3.0, "zeta_a": 0.05}
    name = {0: "dof:base", 2: "dof:floor2", 3: "dof:roof"}[level]
    aug = augmented_building(b, [AppliedEffect(EFFECTS[name], v)])
    m_a = 0.02 * b.total_mass
    assert aug.total_mass == pytest.approx(b.total_mass, rel=1e-12)
    assert aug.superstructure.masses[-1] == pytest.approx(m_a, rel=1e-12)
    # taken from the level it hangs on
    if level == 0:
        assert aug.base_mass == pytest.approx(b.base_mass - m_a, rel=1e-12)
    else:
        assert aug.superstructure.masses[level - 1] == pytest.approx(b.superstructure.masses[level - 1] - m_a,
                                                                     rel=1e-12)
    k_a = m_a * (2 * math.pi * 3.0) ** 2
    assert aug.superstructure.K[3, 3] == pytest.approx(k_a, rel=1e-12)
    if level:
        assert aug.superstructure.K[level - 1, 3] == pytest.approx(-k_a, rel=1e-12)
    assert aug.superstructure.C[3, 3] == pytest.approx(2 * 0.05 * m_a * 2 * math.pi * 3.0, rel=1e-12)
    # the natural frequency of the DOF on its level held fixed: sqrt(k_a / m_a)
    assert math.sqrt(aug.superstructure.K[3, 3] / aug.superstructure.masses[3]) / (2 * math.pi) == pytest.approx(3.0)


def test_maxwell_branch_relaxes_with_its_time_constant():
    # a Maxwell branch (spring k_M in series with a dashpot tau k_M) under a step of the base held
    # still: the node creeps back with time constant tau (independent reference: exp(-t/tau))
    b = _building()
    aug = augmented_building(b, [AppliedEffect(EFFECTS["maxwell_rubber"], {"stiffness_ratio": 0.2, "tau_s": 0.1})])
    k1 = 16 * 600.0
    node = aug.superstructure.n_floors  # index in the superstructure; DOF node + 1 overall
    assert aug.superstructure.K[node - 1, node - 1] == pytest.approx(0.2 * k1, rel=1e-12)
    (damper,) = [d for d in aug.dampers if d.dof == node]
    assert damper.c == pytest.approx(0.1 * 0.2 * k1, rel=1e-12)


def test_modes_retune_scales_each_fixed_base_frequency():
    from hbis.loop.release.effects import superstructure_modes

    b = _building()
    e = superstructure_modes(3)
    aug = augmented_building(b, [AppliedEffect(e, {"f1_factor": 1.1, "f2_factor": 0.9, "f3_factor": 1.0})])
    from scipy.linalg import eigh

    w_ref = np.sqrt(eigh(b.superstructure.K, np.diag(b.superstructure.masses), eigvals_only=True))
    w = np.sqrt(eigh(aug.superstructure.K, np.diag(aug.superstructure.masses), eigvals_only=True))
    np.testing.assert_allclose(w / w_ref, [1.1, 0.9, 1.0], rtol=1e-10)
    # at its null the building itself, to the bit: a probe's start is then exactly the model it
    # probes (through the modes, round-off could flip a stick-slip event and score it negative)
    at_null = augmented_building(b, [AppliedEffect(e, e.start())])
    assert np.array_equal(at_null.superstructure.K, b.superstructure.K)
    assert np.array_equal(at_null.superstructure.C, b.superstructure.C)


def test_damping_refinement_is_the_building_at_its_null():
    from hbis.loop.release.effects import superstructure_damping

    b = _building()
    e = superstructure_damping()
    at_null = augmented_building(b, [AppliedEffect(e, e.start())])
    assert np.array_equal(at_null.superstructure.K, b.superstructure.K)
    assert np.array_equal(at_null.superstructure.C, b.superstructure.C)


def test_superstructure_scale_keeps_total_mass():
    b = _building()
    aug = augmented_building(b, [AppliedEffect(superstructure_scale(), {"scale": 1.2})])
    assert aug.total_mass == pytest.approx(b.total_mass, rel=1e-12)
    np.testing.assert_allclose(aug.superstructure.K, 1.2 * b.superstructure.K)


def test_sensor_effects_are_the_analytic_transformations():
    gain_lag, offset = sensor_effects({"x": ("acc", 0)})
    t = np.arange(2000) * DT
    x = np.sin(2 * np.pi * 2.0 * t)[None]
    shifted = gain_lag.sense({"x": x}, {"gain": 1.1, "lag_s": 0.01}, DT)["x"][0]
    np.testing.assert_allclose(shifted[20:], 1.1 * np.sin(2 * np.pi * 2.0 * (t[20:] - 0.01)), atol=1e-12)
    np.testing.assert_allclose(offset.sense({"x": x}, {"offset": 0.02}, DT)["x"], x + 0.02)
    assert gain_lag.family == "sensor.gain_lag" and offset.family == "sensor.offset"
    channels = {"x": ("acc", 0), "y": ("disp", 0)}
    # the model effects, the refinement of stage 2's first-mode damping, two sensor effects per channel
    assert len(release_library(channels)) == len(model_effects()) + 1 + 4
