"""Baseline fitting (Eqs 2.1–2.6) against analytic motions."""

from __future__ import annotations

import numpy as np
import pytest

from scipy.integrate import cumulative_trapezoid

from hbis.errors import RecordError
from hbis.signal import baseline_fit, end_conditions, integrate

DT = 1e-3


def free_vibration(td=3.0, u0=0.1, u_res=0.02):
    """A discrete motion at rest at both ends, from u0 to u_res.

    A decaying 0.7 Hz oscillation enveloped by x³(1−x)³ (zero value, slope and
    curvature at both ends) plus the cubic that makes its trapezoidal integrals
    meet v(td) = 0 and u(td) = u_res; checked below with scipy's own trapezoid.
    """
    t = np.arange(0, td + DT / 2, DT)
    x = t / td
    shape = 40 * x**3 * (1 - x) ** 3 * np.exp(-t) * np.sin(2 * np.pi * 0.7 * t)
    basis = np.vstack([t**k for k in range(4)])
    vb = np.vstack([cumulative_trapezoid(b, dx=DT, initial=0) for b in basis])
    ub = np.vstack([cumulative_trapezoid(b, dx=DT, initial=0) for b in vb])
    v_s = cumulative_trapezoid(shape, dx=DT, initial=0)
    u_s = cumulative_trapezoid(v_s, dx=DT, initial=0)
    A = np.array([basis[:, 0], basis[:, -1], vb[:, -1], ub[:, -1]])
    c = np.linalg.solve(A, [0, 0, -v_s[-1], u_res - u0 - u_s[-1]])
    acc = shape + c @ basis
    vel = cumulative_trapezoid(acc, dx=DT, initial=0)
    disp = u0 + cumulative_trapezoid(vel, dx=DT, initial=0)
    assert abs(vel[-1]) < 1e-14 and abs(disp[-1] - u_res) < 1e-14 and abs(acc[0]) + abs(acc[-1]) < 1e-14
    return t, acc, vel, disp


def test_integrate_is_cumulative_trapezoid():
    x = np.array([0.0, 1.0, 4.0, 9.0])
    np.testing.assert_allclose(integrate(x, 0.5, 2.0), [2.0, 2.25, 3.5, 6.75])


def test_fit_removes_polynomial_baseline_and_meets_end_conditions():
    t, acc, vel, disp = free_vibration()
    drift = 2e-3 + 1e-3 * t - 5e-4 * t**2 + 1e-4 * t**3  # a cubic baseline error (m/s²)
    noisy = acc + drift
    noisy[0] += 0.05  # a wild first sample: replaced by the robust level a_start
    a, v, d, coeffs = baseline_fit(noisy, DT, u_start=disp[0], u_end=disp[-1],
                                   a_start=drift[0], a_end=drift[-1])
    # the cubic baseline lies in the correction space: recovered to round-off
    np.testing.assert_allclose(coeffs, -np.array([2e-3, 1e-3, -5e-4, 1e-4]), atol=1e-9)
    np.testing.assert_allclose(a, acc, atol=1e-9)
    np.testing.assert_allclose(v, vel, atol=1e-10)
    np.testing.assert_allclose(d, disp, atol=1e-10)
    assert a[0] == 0 and abs(a[-1]) < 1e-12 and v[0] == 0 and abs(v[-1]) < 1e-12
    assert d[0] == disp[0] and d[-1] == pytest.approx(disp[-1], abs=1e-12)


def test_end_conditions_are_medians_of_quiet_stretches():
    rng = np.random.default_rng(1)
    a = rng.normal(0.0, 0.02, 10_000)
    a[:4000] += 0.003
    a[6000:] -= 0.001
    ec = end_conditions(a, DT, 4000, 5999, quiet_s=2.0)
    # standard error of a median of 2000 samples: 1.25 * 0.02 / sqrt(2000) = 5.6e-4
    assert ec.a_start == pytest.approx(0.003, abs=4 * 5.6e-4)
    assert ec.a_end == pytest.approx(-0.001, abs=4 * 5.6e-4)


def test_too_short_window_is_an_error():
    with pytest.raises(RecordError, match="at least 5"):
        baseline_fit(np.zeros(3), DT, u_start=0, u_end=0, a_start=0, a_end=0)
