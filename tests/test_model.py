"""Model layer: validation, modal construction, global assembly (Eq 4.40), lumping."""

from __future__ import annotations

import numpy as np
import pytest
from engine_cases import augusta_config

from hbis.errors import ModelError
from hbis.model import BilinearBearing, Building, CoulombSliders, Superstructure, ViscousDamper
from hbis.model.assembly import Assembly, FrictionGroups
from hbis.engine.timeloop import step_data

# Eq 4.40 as printed (C in 1e3 kN s/m, K in 1e6 kN/m)
C_440 = np.array([[4.25, -3.84, -0.92, 0.50], [-3.84, 6.19, -0.83, -1.52],
                  [-0.92, -0.83, 2.69, -0.94], [0.50, -1.52, -0.94, 1.96]]) * 1e3
K_440 = np.array([[2.10, -2.69, 0.54, 0.05], [-2.69, 5.63, -3.27, 0.33],
                  [0.54, -3.27, 4.96, -2.23], [0.05, 0.35, -2.23, 1.85]]) * 1e6


@pytest.mark.parametrize("kwargs, field", [
    (dict(k0=-1, k1=1, Q=1), "k0"), (dict(k0=1, k1=0, Q=1), "k1"), (dict(k0=1, k1=2, Q=1), "k1 must be < k0"),
    (dict(k0=2, k1=1, Q=-1), "Q"), (dict(k0=2, k1=1, Q=float("nan")), "Q"), (dict(k0=2, k1=1, Q=1, count=0), "count"),
])
def test_bearing_validation_names_the_field(kwargs, field):
    with pytest.raises(ModelError, match=field):
        BilinearBearing(**kwargs)


@pytest.mark.parametrize("kwargs, field", [
    (dict(mu=-0.01, axial_load_kN=1), "mu"), (dict(mu=0.01, axial_load_kN=float("inf")), "axial_load_kN"),
    (dict(mu=0.01, axial_load_kN=1, count=1.5), "count"),
])
def test_slider_validation_names_the_field(kwargs, field):
    with pytest.raises(ModelError, match=field):
        CoulombSliders(**kwargs)


def test_superstructure_and_building_validation():
    with pytest.raises(ModelError, match=r"masses\[1\]"):
        Superstructure([1.0, -1.0], np.eye(2), np.eye(2))
    with pytest.raises(ModelError, match="shape"):
        Superstructure([1.0, 1.0], np.eye(3), np.eye(2))
    with pytest.raises(ModelError, match="symmetric"):
        Superstructure([1.0, 1.0], [[1, 2], [0, 1]], np.eye(2))
    with pytest.raises(ModelError, match="frequencies_hz"):
        Superstructure.from_modal([1, 1], [1, -2], [0.01, 0.01], np.eye(2))
    with pytest.raises(ModelError, match="base_mass"):
        Building(0.0, None)
    with pytest.raises(ModelError, match="dof"):
        Building(1.0, None, (BilinearBearing(2, 1, 1, dof=1),))
    with pytest.raises(ModelError, match="ViscousDamper.c"):
        ViscousDamper(-1.0)


def test_global_matrices_match_eq_4_40():
    asm = augusta_config().building.assemble()
    assert np.allclose(np.diag(asm.M), [797.5, 733.3, 589.5, 279.6])
    # the printed matrices are rounded to 0.01 of their unit (and K is printed
    # slightly asymmetric: 0.33 vs 0.35); compare relative to the largest entry
    for ours, printed in ((asm.C, C_440), (asm.K, K_440)):
        dev = np.abs(ours - printed) / np.abs(printed).max()
        print("largest deviation / largest entry:", dev.max(), "at", np.unravel_index(dev.argmax(), dev.shape))
        assert dev.max() <= 0.02
    # rigid-body motion is free: K·1 = C·1 = 0 (Eq 4.7b)
    assert np.allclose(asm.K @ np.ones(4), 0, atol=1e-6 * np.abs(asm.K).max())
    assert np.allclose(asm.C @ np.ones(4), 0, atol=1e-9 * np.abs(asm.C).max())


def test_modal_construction_reproduces_frequencies():
    ss = augusta_config().building.superstructure
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(np.diag(ss.masses), ss.K)).real)
    f = np.sqrt(w2) / (2 * np.pi)
    # the printed modes are rounded (not exactly M-orthogonal), so the
    # frequencies of M(Σ ω² φφᵀ/M_n)M move by the rounding only
    assert f == pytest.approx([4.1, 12.8, 19.9], rel=0.02)


def test_sliders_on_one_dof_are_lumped_and_bearings_too():
    asm = augusta_config().building.assemble()
    assert asm.friction.F_f0 == pytest.approx([0.0113 * 13900])
    assert asm.rubber.k_e == pytest.approx([16 * 2116.0])
    assert asm.rubber.F_y == pytest.approx([16 * 40.2 * 2116 / (2116 - 600)])


def test_unlumped_sliders_make_D_singular_and_are_reported():
    asm = augusta_config().building.assemble()
    two = FrictionGroups(np.hstack([asm.friction.B, asm.friction.B]), np.repeat(asm.friction.F_f0 / 2, 2))
    bad = Assembly(asm.M, asm.C, asm.K, asm.rubber, two)
    with pytest.raises(ModelError, match="lump"):
        step_data(bad, 0.001)
    assert np.all(np.linalg.eigvalsh(step_data(asm, 0.001).Dn) > 0)


def test_bearings_with_different_yield_displacement_stay_separate():
    b = Building(100.0, None, (BilinearBearing(1000, 100, 10), BilinearBearing(1000, 100, 20)))
    asm = b.assemble()
    assert asm.rubber.k_e.size == 2
    assert np.all(np.linalg.eigvalsh(step_data(asm, 0.001).Dn) > 0)
