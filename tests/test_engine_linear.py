"""Linear model (no yielding, no sliding) against the exact solution."""

from __future__ import annotations

import numpy as np
import pytest
from engine_cases import augusta_config, order
from scipy.linalg import expm

from hbis.engine import GroundAcceleration, simulate_model
from hbis.model import BilinearBearing, Building, ViscousDamper


def _linear_building():
    ss = augusta_config().building.superstructure
    # rubber that never yields (Q huge) acts as a linear spring k0; a damper at the base
    return Building(797.5, ss, (BilinearBearing(2116.0, 600.0, 1e9, count=16),), (), (ViscousDamper(300.0),))


def _exact(building, dt, acc, t):
    """Exact response to piecewise-linear ground acceleration: matrix exponential
    of the augmented state [u, v, ü_g, ü_g'] over each sample interval."""
    asm = building.assemble()
    M, C = asm.M, asm.C
    K = asm.K + asm.rubber.B @ np.diag(asm.rubber.k_e) @ asm.rubber.B.T
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.zeros((2 * n + 2, 2 * n + 2))
    A[:n, n:2 * n] = np.eye(n)
    A[n:2 * n, :n] = -Minv @ K
    A[n:2 * n, n:2 * n] = -Minv @ C
    A[n:2 * n, 2 * n] = -1.0  # −1·ü_g (P = −M 1 ü_g)
    A[2 * n, 2 * n + 1] = 1.0
    E = expm(A * dt)
    x = np.zeros(2 * n + 2)
    out = np.zeros((t.size, n))
    slopes = np.diff(acc) / dt
    for i in range(t.size - 1):
        x[2 * n], x[2 * n + 1] = acc[i], slopes[i]
        x = E @ x
        out[i + 1] = x[:n]
    return out


def test_linear_ground_motion_against_matrix_exponential():
    rng = np.random.default_rng(1)
    dt_rec = 0.01
    acc = np.convolve(rng.standard_normal(600), np.ones(5) / 5, mode="same") * 1.5  # m/s²
    b = _linear_building()
    errs = []
    steps = (0.002, 0.001, 0.0005)
    for h in steps:
        res = simulate_model(b, GroundAcceleration(dt_rec, acc), h, 5.0)
        tt = res.time
        acc_h = np.interp(tt, np.arange(acc.size) * dt_rec, acc, right=0.0)
        ex = _exact(b, h, acc_h, tt)
        errs.append(np.abs(res.u - ex).max())
        assert np.all(np.abs(res.F_p) < 1e9 * 16 * 2116 / 1516)  # never reaches F_y: no yielding
    peak = np.abs(ex).max()
    print("linear: errors", errs, "peak", peak, "orders", order(errs, steps))
    assert errs[1] <= 1e-3 * peak
    assert np.all(order(errs, steps) == pytest.approx(2.0, abs=0.2))
