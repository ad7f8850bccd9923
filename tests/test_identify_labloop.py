"""Lab loops: exact bilinear device-mode force, loop geometry, Eq 3.2 fit, Table 3.2 checks,
and the Table 3.4 derived properties (Eqs 3.7-3.8) of the bilinear bearing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hbis.errors import ConfigError
from hbis.identify.cmaes import ParameterSpace
from hbis.identify.labloop import (
    NONPHYSICAL_FITNESS,
    BilinearLoopFitness,
    bilinear_force,
    bilinear_issues,
    cycle_bounds,
    identify_bilinear_loop,
    loop_properties,
)
from hbis.identify.stats import isolation_properties, kelly_damping_ratio

# Table 3.1, dynamic test 1 (one bearing)
K0, K1, Q = 5413.0, 802.0, 37.0
T = np.arange(0.0, 7.0, 0.005)
STROKE = 0.15 * np.sin(2 * np.pi * 0.5 * T)  # gamma = 1 at t_e = 150 mm, 0.5 Hz, 3.5 cycles
SPACE = ParameterSpace(("k0", "k1", "Q"), (4000, 700, 30), (1000, 100, 5), (10000, 2000, 100), 0.25,
                       units=("kN/m", "kN/m", "kN"))


def test_bilinear_force_branches_by_hand():
    uy = Q / (K0 - K1)  # 37 / 4611 = 8.024e-3 m
    Fy = Q * K0 / (K0 - K1)  # = Q + k1 uy = 43.44 kN
    u = np.array([0.5 * uy, uy, 0.1, 0.1 - Fy / K0, 0.1 - 2 * Fy / K0, -0.1])
    F = bilinear_force(u, K0, K1, Q)
    expected = [
        K0 * 0.5 * uy,  # elastic
        Q + K1 * uy,  # yield point, on F = Q + k1 u (= Fy)
        Q + K1 * 0.1,  # loading branch
        Q + K1 * 0.1 - Fy,  # unloading with k0 ...
        Q + K1 * 0.1 - 2 * Fy,  # ... over an elastic range of 2 Fy, reaching ...
        -Q + K1 * -0.1,  # ... the reversed branch F = -Q + k1 u
    ]
    np.testing.assert_allclose(F, expected, rtol=1e-12)
    assert F[1] == pytest.approx(Fy, rel=1e-12)
    np.testing.assert_allclose(F[4], -Q + K1 * u[4], rtol=1e-12)


def test_bilinear_force_is_exact_for_piecewise_linear_strokes():
    # a coarse and a 50x refined sampling of the same piecewise-linear stroke agree at the
    # coarse samples (return mapping is exact for monotonic steps)
    knots = np.array([0.0, 0.12, -0.05, 0.08, -0.13, 0.02])
    coarse = bilinear_force(knots, K0, K1, Q)
    fine_u = np.concatenate([np.linspace(a, b, 50, endpoint=False) for a, b in zip(knots[:-1], knots[1:])] + [knots[-1:]])
    fine = bilinear_force(fine_u, K0, K1, Q)
    np.testing.assert_allclose(fine[::50], coarse, rtol=1e-12, atol=1e-12)


def test_loop_properties_of_known_shapes():
    # unit square [0,1]x[0,1], clockwise: A = 1, int u^2 = int F^2 = 1/3, int uF = 1/4
    p = loop_properties(np.array([0, 0, 1, 1.0]), np.array([0, 1, 1, 0.0]))
    np.testing.assert_allclose([p.area, p.I_uu, p.I_ff, p.I_uf], [1, 1 / 3, 1 / 3, 1 / 4], rtol=1e-14)
    # rectangle [-a,a]x[-b,b]: A = 4ab, int u^2 = (2b)(2a)^3/12, int F^2 = (2a)(2b)^3/12, int uF = 0
    a, b = 0.1, 40.0
    p = loop_properties(np.array([-a, a, a, -a]), np.array([-b, -b, b, b]))
    np.testing.assert_allclose([p.area, p.I_uu, p.I_ff], [4 * a * b, 2 * b * (2 * a) ** 3 / 12, 2 * a * (2 * b) ** 3 / 12],
                               rtol=1e-14)
    assert abs(p.I_uf) < 1e-12


def test_steady_bilinear_cycle_dissipates_4Q_D_minus_Dy():
    # Eq 3.7d per bearing: W = 4 Q (D - D_y) for a cycle of amplitude D
    s, e = cycle_bounds(STROKE, 2)
    F = bilinear_force(STROKE[:e], K0, K1, Q)[s:]
    D, Dy = 0.15, Q / (K0 - K1)
    assert loop_properties(STROKE[s:e], F).area == pytest.approx(4 * Q * (D - Dy), rel=2e-4)  # 200 samples/cycle


def test_cycle_bounds():
    assert cycle_bounds(STROKE, 0) == (0, 401)
    assert cycle_bounds(STROKE, 2) == (801, 1201)
    assert cycle_bounds(STROKE) == (801, 1201)
    with pytest.raises(ConfigError, match="holds 3"):
        cycle_bounds(STROKE, 3)


@pytest.mark.parametrize("noise, seed", [(0.0, 0), (0.01, 1), (0.01, 5)])
def test_fit_recovers_synthetic_loop(noise, seed):
    rng = np.random.default_rng(seed)
    F = bilinear_force(STROKE, K0, K1, Q)
    F = F + noise * np.abs(F).max() * rng.standard_normal(F.shape)
    res = identify_bilinear_loop(STROKE, F, SPACE, cycle=cycle_bounds(STROKE, 2), runs=3, seed=1, scheduler=None)
    err = np.array([res.k0 / K0, res.k1 / K1, res.Q / Q]) - 1
    if noise == 0:
        np.testing.assert_allclose(err, 0, atol=1e-4)  # measured < 1e-6
    else:
        # 1 % force noise (of the peak), measured over 5 seeds: k0 within 2.9 %, k1 0.24 %, Q 0.17 %;
        # k0 is the weakly identified parameter (Sec 3.3.2)
        assert abs(err[0]) <= 0.05 and abs(err[1]) <= 0.01 and abs(err[2]) <= 0.01, err
    assert res.physical and res.run_issues == ((),) * 3
    assert str(res.identification.repeat) == "3/3"


def test_table_3_2_nonphysical_solutions_are_reported():
    # Table 3.2 (static test 1): runs 1, 3 / run 2 / runs 4-10
    assert set(bilinear_issues(-2202, 694, -27)) == {
        "k0 = -2202 kN/m is not positive",
        "k1 = 694 kN/m is not below k0 = -2202 kN/m (no post-elastic branch)",
        "Q = -27 kN is not positive",
    }
    assert bilinear_issues(746, -2108, 400) == ("k1 = -2108 kN/m is negative (softening)",)
    assert bilinear_issues(3509, 658, 27, amplitude=0.15) == ()
    # a loop that never yields: u_y = 400/(746-100) = 0.62 m > 0.15 m
    assert "never yields" in bilinear_issues(746, 100, 400, amplitude=0.15)[0]
    # k0 on its bound
    assert bilinear_issues(1000.0, 658, 27, space=SPACE) == ("k0 on its lower bound",)
    # the fitness walls the non-physical domain off instead of simulating it
    s, e = cycle_bounds(STROKE, 2)
    F = bilinear_force(STROKE, K0, K1, Q)
    fit = BilinearLoopFitness(STROKE, loop_properties(STROKE[s:e], F[s:e]), s, e)
    f = fit(np.array([[K0, K1, Q], [700.0, 800.0, 37.0], [K0, K1, -3.0]]))
    assert f[0] < 1e-20 and np.all(f[1:] >= NONPHYSICAL_FITNESS)


def test_bad_loop_input():
    with pytest.raises(ConfigError, match="need k0 > k1"):
        bilinear_force(STROKE, 800, 900, 30)
    with pytest.raises(ConfigError, match="must be"):
        identify_bilinear_loop(STROKE, STROKE, ParameterSpace(("a", "b", "c"), (1, 1, 1), (0, 0, 0), (2, 2, 2)),
                               scheduler=None)
    with pytest.raises(ConfigError, match="equal 1-D"):
        identify_bilinear_loop(STROKE, STROKE[:-1], SPACE, scheduler=None)


def test_bilinear_fit_of_a_measured_friction_damper_loop():
    """What the bilinear fit gives on a measured friction-damper sine test (not a bearing).

    The loop is nearly rectangular and asymmetric (force at the stroke's zero crossings +14.2 /
    -19.8 kN). The bilinear fit comes out with k1 close to 0 (a friction element has no
    post-slip stiffness), Q near the mean friction force, and the dissipated energy matched:
    measured here Q = 15.7 kN vs 17.0 kN, area 0.944 vs 0.928 kN m, k1/k0 = 0.6 %.
    """
    pytest.importorskip("hbis.io.records")
    from conftest import shared_path
    from hbis.io.records import load_device_test

    rec = load_device_test(shared_path("real", "friction_damper_brfd", "d2_sine_0.5Hz_1in_36lb.json"))
    u, F = rec.stroke_m, rec.force_kN
    space = ParameterSpace(("k0", "k1", "Q"), (1e4, 100, 20), (1e2, -2000, 1), (1e6, 5000, 100), 0.25)
    res = identify_bilinear_loop(u, F, space, runs=3, seed=1, scheduler=None)
    s, e = res.cycle
    c = u[s:e] - 0.5 * (u[s:e].max() + u[s:e].min())
    crossings = np.flatnonzero(np.sign(c[:-1]) != np.sign(c[1:]))
    friction = np.mean(np.abs(F[s:e][crossings]))  # independent estimate of the slip force
    area_meas = loop_properties(u[s:e], F[s:e]).area
    area_fit = loop_properties(u[s:e], bilinear_force(u[:e], res.k0, res.k1, res.Q)[s:]).area
    assert abs(res.Q / friction - 1) < 0.10
    assert abs(area_fit / area_meas - 1) < 0.03
    assert abs(res.k1) < 0.02 * res.k0


def test_table_3_4_properties_of_test_9_by_hand():
    # Table 3.3 test 9: m = 2400 t, k0 = 2116, k1 = 600 kN/m, Q = 40.2 kN, mu = 1.13 %; D = 10.1 cm
    p = isolation_properties(m=2400, k0=2116, k1=600, Q=40.2, mu=0.0113, D=0.101)
    # D_y = 40.2 / (2116 - 600) = 40.2 / 1516 = 0.0265172 m            (Table 3.4: 2.7 cm)
    assert p.D_y == pytest.approx(0.0265172, rel=1e-5)
    # k_eff = 40.2 / 0.101 + 600 = 398.020 + 600 = 998.020 kN/m         (998)
    assert p.k_eff == pytest.approx(998.020, rel=1e-6)
    # T_0 = 2 pi sqrt(2400 / (16 * 2116)) = 2 pi sqrt(0.0708885) = 1.67289 s   (1.67)
    # T_eff = 2 pi sqrt(2400 / 15968.3) = 2.43588 s                     (2.44)
    # T_1 = 2 pi sqrt(2400 / 9600) = pi = 3.14159 s                     (3.14)
    assert (p.T_0, p.T_eff, p.T_1) == pytest.approx((1.67289, 2.43588, math.pi), rel=1e-5)
    assert (p.f_0, p.f_eff, p.f_1) == pytest.approx((1 / 1.67289, 1 / 2.43588, 1 / math.pi), rel=1e-5)
    # W_D^RB = 16 * 4 * 40.2 * (0.101 - 0.0265172) = 2572.8 * 0.0744828 = 191.629 kN m   (191.7)
    # W_D^SB = 4 * 0.0113 * 13900 * 0.101 = 63.4563 kN m                (63.6: mu printed to 0.01 %)
    assert p.W_D_rubber == pytest.approx(191.629, rel=1e-5)
    assert p.W_D_sliders == pytest.approx(63.4563, rel=1e-5)
    # 2 pi * 16 * 998.020 * 0.101^2 = 1023.49; zeta = 191.629 / 1023.49 = 0.187232, 63.4563 / 1023.49
    # = 0.0620002, total 0.249232                                        (18.7 %, 6.2 %, 24.9 %)
    assert (p.zeta_rubber, p.zeta_sliders, p.zeta_eq) == pytest.approx((0.187232, 0.0620002, 0.249232), rel=1e-5)
    # and against Table 3.4 within its printed rounding (mu in [1.125, 1.135] % for W_D^SB)
    assert abs(p.D_y * 100 - 2.7) <= 0.05 and abs(p.k_eff - 998) <= 0.5
    assert abs(p.T_0 - 1.67) <= 0.005 and abs(p.T_eff - 2.44) <= 0.005 and abs(p.T_1 - 3.14) <= 0.005
    assert abs(p.W_D_rubber - 191.7) <= 0.1 + 0.05
    # W_D^SB: mu = 1.13 % stands for any mu in [1.125, 1.135) %; the printed 63.6 (+-0.05) must lie
    # in what the function gives over that interval: [63.175, 63.737] kN m
    lo, hi = (isolation_properties(m=2400, k0=2116, k1=600, Q=40.2, mu=mu, D=0.101) for mu in (0.01125, 0.01135))
    assert lo.W_D_sliders - 0.05 <= 63.6 <= hi.W_D_sliders + 0.05
    assert lo.zeta_sliders - 0.0005 <= 0.062 <= hi.zeta_sliders + 0.0005  # 6.2 %
    assert abs(100 * p.zeta_rubber - 18.7) <= 0.05 and abs(100 * p.zeta_eq - 24.9) <= 0.05


def test_eq_3_8_matches_eq_3_7e():
    # Kelly's closed form with a = k0/k1 - 1 equals Eq 3.7e for the rubber bearings, and its
    # maximum over D sits at y = 1 + sqrt(1 + a)
    zeta, zeta_max = kelly_damping_ratio(2116, 600, 40.2, 0.101)
    assert zeta == pytest.approx(isolation_properties(m=2400, k0=2116, k1=600, Q=40.2, mu=0.0, D=0.101).zeta_rubber,
                                 rel=1e-12)
    Dy = 40.2 / 1516
    D = np.linspace(Dy * 1.001, 20 * Dy, 20001)
    zetas = [kelly_damping_ratio(2116, 600, 40.2, d)[0] for d in D]
    assert max(zetas) == pytest.approx(zeta_max, rel=1e-6)
    a = 2116 / 600 - 1
    assert D[int(np.argmax(zetas))] / Dy == pytest.approx(1 + math.sqrt(1 + a), rel=1e-3)
