"""NTC08 / EC8 elastic spectra against values worked by hand (arithmetic written out below)."""

from __future__ import annotations

import numpy as np
import pytest

from hbis.earthquake.code import (
    code_displacement_demand,
    damping_correction,
    eurocode8_spectrum,
    ntc08_spectrum,
)
from hbis.errors import ModelError

g = 9.80665
HAND = dict(rel=1e-9)  # the hand values below are carried to 10+ significant digits


def test_ntc08_soil_c_by_hand():
    # a_g = 0.289 g, F0 = 2.40, T_C* = 0.50 s, soil C, T1 (S_T = 1):
    #   S_S = 1.70 − 0.60·2.40·0.289 = 1.70 − 0.41616 = 1.28384          (in [1.00, 1.50])
    #   C_C = 1.05·0.50^−0.33 = 1.05·1.256999... = 1.319864043
    #   T_C = C_C·T_C* = 0.6599320216 s,  T_B = T_C/3 = 0.2199773405 s
    #   T_D = 4·0.289 + 1.6 = 2.756 s
    #   a_g = 0.289·9.80665 = 2.83412185 m/s²;  plateau a_g·S·η·F0 (η = 1 at 5 %)
    #       = 2.83412185·1.28384·2.40 = 8.732541590 m/s²
    spec = ntc08_spectrum(0.289, 2.40, 0.50, soil="C")
    assert spec.S == pytest.approx(1.28384, **HAND)
    assert spec.TC == pytest.approx(0.6599320216, **HAND)
    assert spec.TB == pytest.approx(0.2199773405, **HAND)
    assert spec.TD == pytest.approx(2.756, **HAND)
    T = np.array([0.0, 0.2199773405 / 2, 0.4, 1.0, 3.0])
    expected = [
        2.83412185 * 1.28384,  # T = 0: a_g·S = 3.638558996
        3.638558996 * (1 + (2.40 - 1) * 0.5),  # T_B/2: a_g S [1 + (ηF0 − 1)/2] = 6.185550293
        8.732541590,  # plateau
        8.732541590 * 0.6599320216 / 1.0,  # T_C/T branch: 5.762883826
        8.732541590 * 0.6599320216 * 2.756 / 9.0,  # T_C·T_D/T²: 1.764723091
    ]
    np.testing.assert_allclose(spec.psa(T, 0.05), expected, rtol=1e-9)


def test_displacement_demand_eq_4_41_by_hand():
    # Same site, T_is = 2.44 s (T_C < T_is < T_D), ζ = 18.7 %:
    #   η = √(10/(5 + 18.7)) = √0.4219409 = 0.6495698025
    #   S_e = 8.732541590·0.6495698025·0.6599320216/2.44 = 1.534137... m/s²
    #   d = S_e·(2.44/2π)² = 1.534137·0.150807 = 0.2313639985 m
    # (the thesis quotes 24.5 cm for its — unstated — F0, T_C* and soil at Augusta)
    spec = ntc08_spectrum(0.289, 2.40, 0.50, soil="C")
    assert damping_correction(0.187) == pytest.approx(0.6495698025, **HAND)
    assert code_displacement_demand(spec, 2.44, 0.187) == pytest.approx(0.2313639985, **HAND)


def test_soil_factor_bounds_and_topography():
    # soil B, a_g = 0.05 g, F0 = 2.5: 1.40 − 0.40·2.5·0.05 = 1.35 → capped at 1.20
    assert ntc08_spectrum(0.05, 2.5, 0.3, soil="B").S == pytest.approx(1.20, **HAND)
    # soil D, a_g = 0.5 g, F0 = 2.5: 2.40 − 1.50·2.5·0.5 = 0.525 → floored at 0.90
    assert ntc08_spectrum(0.5, 2.5, 0.3, soil="D").S == pytest.approx(0.90, **HAND)
    # soil A, category T4: S = 1.0·1.4; C_C = 1 so T_C = T_C* = 0.3 s
    spec = ntc08_spectrum(0.2, 2.5, 0.3, soil="A", topography="T4")
    assert spec.S == pytest.approx(1.4, **HAND) and spec.TC == pytest.approx(0.3, **HAND)
    assert ntc08_spectrum(0.2, 2.5, 0.3, topography=1.1).S == pytest.approx(1.1, **HAND)


def test_damping_correction_floor():
    # ξ = 50 %: √(10/55) = 0.4264 < 0.55 → 0.55;  ξ = 5 % → 1;  ξ = 0 → √2
    assert damping_correction(0.50) == 0.55
    assert damping_correction(0.05) == pytest.approx(1.0, **HAND)
    assert damping_correction(0.0) == pytest.approx(np.sqrt(2.0), **HAND)


def test_displacement_spectrum_long_periods_by_hand():
    # soil A, a_g = 0.25 g, F0 = 2.5, T_C* = 0.4 s: S = 1, T_C = 0.4 s, T_D = 4·0.25 + 1.6 = 2.6 s,
    # T_E = 4.5 s, T_F = 10 s.  d_g = 0.025·a_g·S·T_C·T_D = 0.025·2.4516625·0.4·2.6 = 0.063743225 m
    #   T = 4.5 s: S_e(T/2π)² = a_g F0 T_C T_D/(4π²) = 0.1614634752 m
    #   T = 7.25 s (half-way T_E→T_F): d_g[F0 + (1 − F0)·0.5] = 0.063743225·1.75 = 0.1115506438 m
    #   T = 12 s: d_g
    spec = ntc08_spectrum(0.25, 2.5, 0.4, soil="A")
    np.testing.assert_allclose(
        spec.sd([4.5, 7.25, 12.0], 0.05), [0.1614634752, 0.1115506438, 0.063743225], rtol=1e-9
    )


def test_eurocode8_type1_ground_b_by_hand():
    # EC8 type 1, ground B: S = 1.2, T_B = 0.15, T_C = 0.5, T_D = 2.0 s; a_g = 0.25 g
    #   T = 1 s: a_g·S·2.5·T_C/T = 0.25·1.2·2.5·0.5 = 0.375 g
    #   T = 0.1 s: a_g S [1 + (2.5 − 1)·0.1/0.15] = 0.25·1.2·2 = 0.6 g
    #   T = 3 s: a_g S 2.5·T_C·T_D/9 = 0.75·1/9 = 0.08333 g
    spec = eurocode8_spectrum(0.25, "B", 1)
    np.testing.assert_allclose(spec.psa([1.0, 0.1, 3.0]) / g, [0.375, 0.6, 0.75 / 9.0], rtol=1e-12)


@pytest.mark.parametrize(
    "call",
    [
        lambda: ntc08_spectrum(0.289, 2.4, 0.5, soil="S1"),
        lambda: ntc08_spectrum(0.289, 2.4, 0.5, topography="T5"),
        lambda: ntc08_spectrum(-0.1, 2.4, 0.5),
        lambda: eurocode8_spectrum(0.2, "B", 3),
        lambda: damping_correction(1.5),
    ],
)
def test_invalid_parameters(call):
    with pytest.raises(ModelError):
        call()
