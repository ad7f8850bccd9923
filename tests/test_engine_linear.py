"""Linear model (no yielding, no sliding) against the exact solution."""

from __future__ import annotations

import numpy as np
import pytest
from engine_cases import augusta_config, order
from scipy.linalg import expm

from hbis.engine import GroundAcceleration, simulate_model
from hbis.model import BilinearBearing, Building, ViscousDamper

K0_TOTAL = 16 * 2116.0  # kN/m: the 16 bearings on their elastic branch


def _linear_building():
    ss = augusta_config().building.superstructure
    # rubber that never yields (Q huge) acts as a linear spring k0; a damper at the base
    return Building(797.5, ss, (BilinearBearing(2116.0, 600.0, 1e9, count=16),), (), (ViscousDamper(300.0),))


def _system(building):
    """M, K (rubber on its elastic branch included) and the first-order matrix A of y = (u, v)."""
    asm = building.assemble()
    M, C = asm.M, asm.C
    K = asm.K + asm.rubber.B @ np.diag(asm.rubber.k_e) @ asm.rubber.B.T
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    return M, K, A


def _exact(building, dt, acc):
    """Exact state (u, v) for ground acceleration linear between the samples ``acc``: matrix
    exponential of the augmented state [u, v, ü_g, ü_g'] over each sample interval."""
    M, _, A = _system(building)
    n = M.shape[0]
    Aa = np.zeros((2 * n + 2, 2 * n + 2))
    Aa[:2 * n, :2 * n] = A
    Aa[n:2 * n, 2 * n] = -1.0  # −1·ü_g (P = −M 1 ü_g)
    Aa[2 * n, 2 * n + 1] = 1.0
    E = expm(Aa * dt)
    x = np.zeros(2 * n + 2)
    out = np.zeros((acc.size, 2 * n))
    slopes = np.diff(acc) / dt
    for i in range(acc.size - 1):
        x[2 * n], x[2 * n + 1] = acc[i], slopes[i]
        x = E @ x
        out[i + 1] = x[:2 * n]
    return out


def _trapezoidal_bound(building, h, acc, y):
    """Bound on |u_i − u_i,exact| of the trapezoidal rule over the run, per DOF.

    For y' = A y + f(t) with f linear within each step, the defect of the exact solution in one
    step is  y(t+h) − y(t) − h/2 (y'(t) + y'(t+h)) = −h³/12 y'''(ξ),  y''' = A² y' + A f'.  With
    W = diag(K, M) (the energy norm ‖y‖² = uᵀKu + vᵀMv) and C ≥ 0, WA + AᵀW = diag(0, −2C) ≤ 0, so
    the trapezoidal step (I − hA/2)⁻¹(I + hA/2) and (I − hA/2)⁻¹ do not increase that norm and the
    global error is at most the sum of the defects:  ‖e‖_W ≤ Σ_steps h³/12 max ‖y'''‖_W  (the max
    over a step taken at its two ends, which leaves the bound exact to leading order in h).  The
    largest |e_i| with eᵀKe ≤ ‖e‖_W² is ‖e‖_W √(K⁻¹)_ii.  The engine's linear part is this rule:
    u₁ = u + h/2 (v + v₁) and the equation of motion averaged over the step (docs/engine.md)."""
    M, K, A = _system(building)
    n = M.shape[0]
    W = np.block([[K, np.zeros((n, n))], [np.zeros((n, n)), M]])
    one = np.r_[np.zeros(n), -np.ones(n)]
    slopes = np.diff(acc) / h
    worst = np.zeros(acc.size - 1)
    for end in (0, 1):
        i = np.arange(acc.size - 1) + end
        yp = y[i] @ A.T + acc[i, None] * one
        y3 = yp @ (A @ A).T + (slopes[:, None] * one) @ A.T
        worst = np.maximum(worst, np.sqrt(np.einsum("ti,ij,tj->t", y3, W, y3)))
    return h**3 / 12 * worst.sum() * np.sqrt(np.diag(np.linalg.inv(K)))


def test_linear_ground_motion_against_matrix_exponential():
    rng = np.random.default_rng(1)
    dt_rec = 0.01
    acc = np.convolve(rng.standard_normal(600), np.ones(5) / 5, mode="same") * 1.5  # m/s²
    b = _linear_building()
    n = 4
    errs = []
    steps = (0.002, 0.001, 0.0005)
    for h in steps:
        res = simulate_model(b, GroundAcceleration(dt_rec, acc), h, 5.0)
        tt = res.time
        acc_h = np.interp(tt, np.arange(acc.size) * dt_rec, acc, right=0.0)  # h divides dt_rec: same input
        y = _exact(b, h, acc_h)
        err = np.abs(res.u - y[:, :n]).max(axis=0)
        bound = _trapezoidal_bound(b, h, acc_h, y)
        errs.append(err.max())
        # within the trapezoidal rule's a-priori error bound (measured 4.5-4.9 % of it at every h)
        assert np.all(err <= bound), (h, err, bound)
        # no yielding: the plastic slip stays at round-off (the slider is never at its capacity)
        # and the bearing force is the elastic one, k0 u_b, to round-off (measured 3e-14 of the
        # peak) and against the exact k0 u_b within k0 x the bound on u_b
        assert np.abs(res.u_p).max() <= 1e-12
        F_peak = np.abs(res.F_e).max()
        assert np.abs(res.F_e[:, 0] - K0_TOTAL * res.u[:, 0]).max() <= 1e-12 * F_peak
        assert np.abs(res.F_e[:, 0] - K0_TOTAL * y[:, 0]).max() <= K0_TOTAL * bound[0]
    peak = np.abs(y[:, :n]).max()
    print("linear: errors", errs, "peak", peak, "orders", order(errs, steps))
    assert np.all(order(errs, steps) == pytest.approx(2.0, abs=0.2))
