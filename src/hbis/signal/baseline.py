"""Baseline fitting with polynomial corrections (thesis Sec 2.2, Eqs 2.1–2.6).

The raw acceleration in the strong-motion window gets a cubic correction
2p2 + 6p3 t + 12p4 t² + 20p5 t³ (Eq 2.1a), so that velocity and displacement get
the matching quartic and quintic ones (Eqs 2.1b, c), with the coefficients fixed
by the six boundary conditions of Eq 2.2.  Integration is the cumulative
trapezoidal rule (the engine's rule); the coefficients are solved for with the
*discrete* trapezoidal integrals of the correction terms, so the end conditions
hold to round-off on the returned arrays, not only to O(dt²).

The end values that enter Eq 2.5 are estimated over stretches of samples, not
read from single ones (see :func:`end_conditions` and docs/signal.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_trapezoid

from hbis.errors import RecordError

__all__ = ["integrate", "EndConditions", "end_conditions", "baseline_fit"]


def integrate(x, dt: float, x0: float = 0.0) -> np.ndarray:
    """Cumulative trapezoidal integral of ``x`` starting at ``x0`` (same length)."""
    return x0 + cumulative_trapezoid(np.asarray(x, dtype=float), dx=dt, initial=0.0)


@dataclass(frozen=True)
class EndConditions:
    """Robust estimates of the raw acceleration level at the window edges.

    Attributes
    ----------
    a_start, a_end : float
        Raw acceleration level (baseline offset) at t1 and t2 (Eqs 2.3c, 2.3f).
    """

    a_start: float
    a_end: float


def end_conditions(acc, dt: float, i1: int, i2: int, quiet_s: float) -> EndConditions:
    """Estimate the baseline level at the window edges from quiet stretches.

    The true acceleration is zero before the release and after the motion, so
    the raw samples there are baseline + noise: a_start is the median of the raw
    acceleration over ``quiet_s`` before t1, a_end over ``quiet_s`` after t2.
    A median of N samples has a standard error ≈ 1.25 σ/√N, against σ for the
    single samples of Eqs 2.3c and 2.3f.

    Parameters
    ----------
    acc : array_like
        Full raw record of one signal.
    dt : float
        Time step (s).
    i1, i2 : int
        Indices of t1 and t2.
    quiet_s : float
        Length of the stretches (s).
    """
    a = np.asarray(acc, dtype=float)
    nq = max(2, round(quiet_s / dt))
    pre = a[max(0, i1 - nq):i1]
    post = a[i2 + 1:i2 + 1 + nq]
    if len(pre) < 2:
        raise RecordError(f"no pre-event samples before t1 (index {i1}) to estimate the baseline")
    if len(post) < 2:
        raise RecordError(f"no post-event samples after t2 (index {i2}) to estimate the baseline")
    return EndConditions(a_start=float(np.median(pre)), a_end=float(np.median(post)))


def baseline_fit(acc, dt: float, *, u_start: float, u_end: float, a_start: float, a_end: float):
    """Adjust a windowed acceleration so that Eq 2.2 holds (Eqs 2.1–2.6).

    The first and last samples, whose true value is zero, are replaced by the
    robust baseline levels ``a_start`` and ``a_end`` before the correction, so
    that the adjusted acceleration is exactly zero there while no single noisy
    sample steers the polynomial.

    Parameters
    ----------
    acc : array_like, shape (n,)
        Raw acceleration over the strong-motion window [t1, t2] (m/s²).
    dt : float
        Time step (s).
    u_start, u_end : float
        Displacements at t1 and t2 (m): u0, u_res for absolute records, 0 for
        relative ones.
    a_start, a_end : float
        Raw acceleration levels at t1 and t2 (m/s²).

    Returns
    -------
    acc, vel, disp : numpy.ndarray
        Adjusted acceleration (m/s²), velocity (m/s) and displacement (m), with
        vel = ∫acc and disp = u_start + ∫vel by the trapezoidal rule, and
        acc[0] = acc[-1] = 0, vel[0] = vel[-1] = 0, disp[0] = u_start,
        disp[-1] = u_end (to round-off).
    coeffs : numpy.ndarray, shape (4,)
        Coefficients c_k of the acceleration correction Σ c_k t^k
        (c_k = (k+1)(k+2) p_{k+2} of Eq 2.1a; p0 = u_start, p1 = 0).
    """
    a = np.array(acc, dtype=float)
    n = len(a)
    if n < 5:
        raise RecordError(f"strong-motion window has {n} samples; at least 5 are needed")
    a[0], a[-1] = a_start, a_end
    t = np.arange(n) * dt
    basis = np.vstack([t**k for k in range(4)])
    vb = np.vstack([integrate(b, dt) for b in basis])
    ub = np.vstack([integrate(b, dt) for b in vb])
    v_raw = integrate(a, dt)
    u_raw = integrate(v_raw, dt)
    # Eq 2.4 written on the discrete (trapezoidal) integrals: a(0), a(td), v(td), u(td).
    A = np.array([basis[:, 0], basis[:, -1], vb[:, -1], ub[:, -1]])
    b = np.array([-a[0], -a[-1], -v_raw[-1], u_end - u_start - u_raw[-1]])
    coeffs = np.linalg.solve(A, b)
    acc_adj = a + coeffs @ basis
    vel = integrate(acc_adj, dt)
    disp = integrate(vel, dt, u_start)
    return acc_adj, vel, disp, coeffs
