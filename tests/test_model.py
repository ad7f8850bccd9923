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


#: Table 4.3 as configured (examples/augusta_test9.toml): base mass, floor masses [t], frequencies
#: [Hz], damping ratios, floors 1-2 of the mode shapes (roof = 1), and half a printed unit of each
TABLE_4_3 = np.array([797.5, 733.3, 589.5, 279.6, 4.1, 12.8, 19.9, 0.0352, 0.0697, 0.0280,
                      0.452, -0.713, 0.638, 0.812, -0.090, -1.026])
HALF_UNIT = np.array([0.05] * 4 + [0.05] * 3 + [0.00005] * 3 + [0.0005] * 6)


def _assembled(p):
    modes = np.vstack([p[10:16].reshape(2, 3), np.ones(3)])
    b = augusta_config().building
    ss = Superstructure.from_modal(p[1:4], p[4:7], p[7:10], modes)
    return Building(p[0], ss, b.bearings, b.sliders, b.dampers).assemble()


def test_global_matrices_match_eq_4_40():
    asm = augusta_config().building.assemble()
    assert np.allclose(np.diag(asm.M), [797.5, 733.3, 589.5, 279.6])
    # the printed matrices are rounded to 0.01 of their unit (and K is printed slightly
    # asymmetric: 0.33 vs 0.35), and they were computed from unrounded inputs: each entry must lie
    # within half a printed unit plus the linearised effect of rounding every input of Table 4.3
    # to its printed digits (measured: at most 0.63 of that bound for K, 0.25 for C)
    base = _assembled(TABLE_4_3)
    bound = {"K": np.full((4, 4), 0.005e6), "C": np.full((4, 4), 0.005e3)}
    for i in range(TABLE_4_3.size):
        dp = np.zeros_like(TABLE_4_3)
        dp[i] = 1e-3 * HALF_UNIT[i]
        moved = _assembled(TABLE_4_3 + dp)
        bound["K"] += np.abs(moved.K - base.K) / 1e-3
        bound["C"] += np.abs(moved.C - base.C) / 1e-3
    np.testing.assert_allclose(base.K, asm.K, rtol=1e-12)
    for name, ours, printed in (("C", asm.C, C_440), ("K", asm.K, K_440)):
        ratio = np.abs(ours - printed) / bound[name]
        print(name, "largest deviation / rounding bound:", ratio.max(), "at", np.unravel_index(ratio.argmax(), ratio.shape))
        assert np.all(ratio <= 1.0), (name, ratio)
    # rigid-body motion is free: K·1 = C·1 = 0 (Eq 4.7b)
    assert np.allclose(asm.K @ np.ones(4), 0, atol=1e-6 * np.abs(asm.K).max())
    assert np.allclose(asm.C @ np.ones(4), 0, atol=1e-9 * np.abs(asm.C).max())


def test_modal_construction_reproduces_frequencies():
    ss = augusta_config().building.superstructure
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(np.diag(ss.masses), ss.K)).real)
    # the printed modes are rounded (not exactly M-orthogonal). With Ψ the printed modes scaled to
    # unit modal mass, G = ΨᵀMΨ = I + E (E off-diagonal, at most 5.2e-4 here), K = MΨΩ²ΨᵀM gives
    # K x = λ M x  <=>  Ω² G y = λ y (x = Ψy): the eigenvalues of the 3x3 matrix Ω(I + E)Ω
    M = np.diag(TABLE_4_3[1:4])
    modes = np.vstack([TABLE_4_3[10:16].reshape(2, 3), np.ones(3)])
    psi = modes / np.sqrt(np.diag(modes.T @ M @ modes))
    E = psi.T @ M @ psi - np.eye(3)
    w = 2 * np.pi * TABLE_4_3[4:7]
    assert w2 == pytest.approx(np.linalg.eigvalsh(np.diag(w) @ (np.eye(3) + E) @ np.diag(w)), rel=1e-12)
    # so the frequencies move by the rounding at second order only (E has no diagonal):
    # λ_i/ω_i² − 1 = Σ_j ω_j² E_ij² / (ω_i² − ω_j²) + O(E³) (measured -8.1e-8, -4.5e-7, 1.9e-7, the
    # estimate within 0.02 % of it; the next term is O(max E) = 5e-4 of it)
    est = [sum(w[j] ** 2 * E[i, j] ** 2 / (w[i] ** 2 - w[j] ** 2) for j in range(3) if j != i) for i in range(3)]
    np.testing.assert_allclose(w2 / w**2 - 1, est, rtol=1e-2)


def test_retuned_superstructure_moves_each_frequency_and_keeps_modes_and_modal_damping():
    # independent reference: scipy's generalised eigensolver on the original and retuned K, M
    from scipy.linalg import eigh

    ss = augusta_config().building.superstructure
    f = np.array([1.2, 0.8, 1.05])
    new = ss.retuned(f)
    w2, phi = eigh(ss.K, np.diag(ss.masses))
    w2n, phin = eigh(new.K, np.diag(new.masses))
    order = np.argsort(np.sqrt(w2) * f)  # the retuned modes in ascending frequency
    np.testing.assert_allclose(np.sqrt(w2n), (np.sqrt(w2) * f)[order], rtol=1e-10)
    # mode shapes (up to sign) and modal damping coefficients φᵀCφ kept
    for j, i in enumerate(order):
        assert abs(phin[:, j] @ np.diag(ss.masses) @ phi[:, i]) == pytest.approx(1.0, abs=1e-9)
        assert phin[:, j] @ new.C @ phin[:, j] == pytest.approx(phi[:, i] @ ss.C @ phi[:, i] * f[i], rel=1e-9)
    Superstructure(new.masses, new.K, new.C)  # valid by construction: the checked constructor accepts it
    with pytest.raises(ModelError, match="frequency_factors"):
        ss.retuned([1.0, 0.0, 1.0])


def test_retuned_superstructure_scales_each_modal_damping_ratio():
    # the ratio c_n/(2ω_n) of scipy's mass-normalised modes, before and after: factor g on each
    # ratio, frequencies and mode shapes kept without frequency factors, and the ratio follows the
    # frequency factor unchanged
    from scipy.linalg import eigh

    ss = augusta_config().building.superstructure
    g = np.array([1.3, 0.6, 1.0])
    w2, phi = eigh(ss.K, np.diag(ss.masses))
    zeta = np.einsum("in,ij,jn->n", phi, ss.C, phi) / (2 * np.sqrt(w2))
    for f in (np.ones(3), np.array([1.1, 1.0, 0.95])):
        new = ss.retuned(f, g)
        w2n, phin = eigh(new.K, np.diag(new.masses))
        np.testing.assert_allclose(np.sqrt(w2n), np.sqrt(w2) * f, rtol=1e-10)  # the order is kept
        np.testing.assert_allclose(np.einsum("in,ij,jn->n", phin, new.C, phin) / (2 * np.sqrt(w2n)), g * zeta,
                                   rtol=1e-9)
    with pytest.raises(ModelError, match="damping_factors"):
        ss.retuned(np.ones(3), [1.0, -0.1, 1.0])


def test_superstructure_with_node_links_it_to_its_level():
    ss = augusta_config().building.superstructure
    new = ss.with_node(2, 5.0, 1e4, 20.0)
    assert new.masses[-1] == 5.0 and new.masses[1] == pytest.approx(ss.masses[1] - 5.0, rel=1e-12)
    # the link's strain energy ½k(x₄ − x₂)² and nothing else added (by hand)
    x = np.array([0.1, -0.2, 0.3, 0.7])
    dK = x @ new.K @ x - x[:3] @ ss.K @ x[:3]
    assert dK == pytest.approx(1e4 * (0.7 + 0.2) ** 2, rel=1e-12)
    assert x @ new.C @ x - x[:3] @ ss.C @ x[:3] == pytest.approx(20.0 * 0.81, rel=1e-12)
    Superstructure(new.masses, new.K, new.C)  # valid by construction
    with pytest.raises(ModelError, match="exceeds the mass of level 1"):
        ss.with_node(1, float(ss.masses[0]) + 1.0, 1e4, 0.0)
    with pytest.raises(ModelError, match="outside 0..3"):
        ss.with_node(4, 1.0, 1e4, 0.0)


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
