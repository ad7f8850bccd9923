"""Exact event-driven response of the rigid block on the hybrid isolation (Eq 3.3), released from a push.

The stage-1 model of the identification (Sec 3.4) is one DOF: the whole building as a rigid
block on ``n`` lumped bilinear rubber bearings, Coulomb sliders and a viscous damper. Per unit
mass, with ``K0 = n k0/m``, ``K1 = n k1/m``, ``Qn = n Q/m``, ``f = μN/m`` and
``γ = 2ζ√K0`` (the damper of :func:`hbis.identify.stage1.isolation_building`),

    ü + γ u̇ + F_e(u)/m + s f = p(t)/m,        s = sign u̇ while sliding.

In every *phase* the rubber is either elastic, ``F_e/m = K0 u + e`` (``e`` fixed by the last
reversal), or yielding in the direction of motion ``r``, ``F_e/m = K1 u + r Qn`` (the bounding
lines of the lumped bilinear model, ``k_e = k0``, ``k_h = k0 k1/(k0 − k1)``,
``F_y = Q k0/(k0 − k1)``: the engine's :class:`~hbis.model.BilinearBearing`), and the load is
linear in time. The motion then obeys

    ü + γ u̇ + κ u = b0 + b1 τ        (κ = K0 or K1, τ from the start of the piece)

with the closed-form solution ``u = A0 + A1 τ + y(τ)``, ``A1 = b1/κ``, ``A0 = (b0 − γ A1)/κ`` and

    y(τ) = e^{−στ} (y0 C(τ) + (ẏ0 + σ y0) S(τ)),
    ẏ(τ) = e^{−στ} (ẏ0 C(τ) − (σ ẏ0 + κ y0) S(τ)),           σ = γ/2, w² = κ − σ²,

where ``C = cos wτ``, ``S = sin(wτ)/w`` (w² > 0), ``cosh``/``sinh(·)/·`` of ``√(−w²)`` (w² < 0) and
``C = 1``, ``S = τ`` (w² = 0): one formula for under-, over- and critically damped phases.
Derivation: ``C' = −w² S`` and ``S' = C`` in all three cases, so ``y'' + 2σ y' + κ y = 0`` and
``y(0) = y0``, ``y'(0) = ẏ0``. The same identities give the addition rule
``C(τ+h) = C(τ)C(h) − w² S(τ)S(h)``, ``S(τ+h) = S(τ)C(h) + C(τ)S(h)``, with which the output samples
of a phase are produced by a recurrence (a few flops each, no transcendental call).

Events (all located on the closed form, no time step):

* **slip onset**: the push holds the block at ``u0`` with the friction at ``sign(u0) f`` and
  ``P0 = F_e(u0) + sign(u0) μN``; the load falls linearly over ``ramp_s`` and the block slips
  when ``p − F_e`` reaches ``−sign(u0) f``, at ``Δt = 2 f/|P0/m| · ramp_s``
  (:meth:`hbis.model.loads.Release.slip_delay`). Never when ``|F_e(u0)| ≤ μN``.
* **velocity zero**: analytic after the ramp (``b1 = 0``): ``ẏ = R e^{−στ} sin(φ − wτ)`` with
  ``R sin φ = ẏ0``, ``R cos φ = (σẏ0 + κy0)/w``, first zero at ``wτ = φ mod π`` (π when the phase
  starts at rest); ``tanh`` and linear forms when over- or critically damped. Inside the ramp
  (``b1 ≠ 0``, a few ms at most) by a 64-point scan and bisection. At the zero the block sticks if
  ``|p − F_e| ≤ μN`` — after the ramp for good, inside it until ``|p − F_e|`` reaches μN again
  (linear in time) — and otherwise reverses; a yielding rubber becomes elastic on reversal.
* **yield** of an elastic rubber moving in direction ``r``: ``u`` reaches
  ``u_y = (r Qn − e)/(K0 − K1)``; ``u`` is monotonic up to the next velocity zero, so the root
  is bracketed and found by the Illinois method.

The responses are sampled on the records' time axis, ``k·dt`` after the slip onset, so that no
interpolation enters the fitness; :func:`release_response` returns them with the onset delay,
:func:`release_distance` only their squared distances from reference histories.
Tested against an independent event-driven solver (``tests/oracles/sdof_piecewise.py``, brentq
events) and against the MLF engine at small steps.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from hbis.errors import ConfigError

__all__ = ["release_response", "release_distance"]

_SCAN = 64  # grid of the velocity-zero scan inside the ramp


@nb.njit(cache=True, inline="always")
def _kernels(w2, tau):
    """C(τ), S(τ) of the module notes."""
    if w2 > 0.0:
        w = math.sqrt(w2)
        return math.cos(w * tau), math.sin(w * tau) / w
    if w2 < 0.0:
        w = math.sqrt(-w2)
        return math.cosh(w * tau), math.sinh(w * tau) / w
    return 1.0, tau


@nb.njit(cache=True, inline="always")
def _at(tau, A0, A1, y0, yv0, sig, w2, kappa):
    """Displacement and velocity of a phase at τ."""
    E = math.exp(-sig * tau)
    C, S = _kernels(w2, tau)
    return (A0 + A1 * tau + E * (y0 * C + (yv0 + sig * y0) * S),
            A1 + E * (yv0 * C - (sig * yv0 + kappa * y0) * S))


@nb.njit(cache=True)
def _velocity_zero(A0, A1, y0, yv0, sig, w2, kappa, s, span):
    """First τ in (0, span] where the velocity of a phase moving in direction ``s`` vanishes; inf
    if none."""
    w = sig * yv0 + kappa * y0
    if A1 == 0.0:
        if w2 > 0.0:
            om = math.sqrt(w2)
            theta = math.atan2(yv0, w / om) % math.pi
            if theta <= 1e-12:
                theta += math.pi
            tau = theta / om
        elif w2 < 0.0:
            mu = math.sqrt(-w2)
            z = yv0 * mu / w if w != 0.0 else 2.0
            tau = math.atanh(z) / mu if 0.0 < z < 1.0 else math.inf
        else:
            tau = yv0 / w if w != 0.0 and yv0 / w > 0.0 else math.inf
        return tau if tau <= span else math.inf
    lo = 0.0  # a load ramp (A1 ≠ 0) always has a finite span
    for j in range(1, _SCAN + 1):
        hi = span * j / _SCAN
        if s * _at(hi, A0, A1, y0, yv0, sig, w2, kappa)[1] <= 0.0:
            for _ in range(200):
                mid = 0.5 * (lo + hi)
                if mid <= lo or mid >= hi:
                    break
                if s * _at(mid, A0, A1, y0, yv0, sig, w2, kappa)[1] <= 0.0:
                    hi = mid
                else:
                    lo = mid
            return hi
        lo = hi
    return math.inf


@nb.njit(cache=True)
def _crossing(A0, A1, y0, yv0, sig, w2, kappa, target, r, tau_end):
    """τ in [0, τ_end] where u reaches ``target`` (u monotonic there, moving in direction r)."""
    a, b = 0.0, tau_end
    fa = r * (_at(a, A0, A1, y0, yv0, sig, w2, kappa)[0] - target)
    fb = r * (_at(b, A0, A1, y0, yv0, sig, w2, kappa)[0] - target)
    side = 0
    for _ in range(200):
        if fb == fa:
            break
        c = b - fb * (b - a) / (fb - fa)
        if not a < c < b:
            c = 0.5 * (a + b)
        fc = r * (_at(c, A0, A1, y0, yv0, sig, w2, kappa)[0] - target)
        if fc >= 0.0:
            b, fb = c, fc
            if side == 1:
                fa *= 0.5
            side = 1
        else:
            a, fa = c, fc
            if side == -1:
                fb *= 0.5
            side = -1
        if b - a <= 1e-15 * (1.0 + b):
            break
    return b


@nb.njit(cache=True)
def _fill(u_out, v_out, k0, k1, T, dt, A0, A1, y0, yv0, sig, w2, kappa):
    """Samples k0 ≤ k < k1 (times k·dt, the phase starting at T) by the addition recurrence."""
    if k1 <= k0:
        return
    tau = k0 * dt - T
    E = math.exp(-sig * tau)
    C, S = _kernels(w2, tau)
    Eh = math.exp(-sig * dt)
    Ch, Sh = _kernels(w2, dt)
    bp = yv0 + sig * y0
    wv = sig * yv0 + kappa * y0
    for k in range(k0, k1):
        tau = k * dt - T
        u_out[k] = A0 + A1 * tau + E * (y0 * C + bp * S)
        v_out[k] = A1 + E * (yv0 * C - wv * S)
        C, S = C * Ch - w2 * S * Sh, S * Ch + C * Sh
        E *= Eh


@nb.njit(cache=True)
def _release_one(K0, K1, Qn, f, gam, u0, ramp, dt, u_out, v_out):
    """One candidate (per unit mass, module notes); writes the samples, returns the onset delay."""
    ns = u_out.size
    s0 = 1.0 if u0 > 0 else -1.0
    if abs(u0) <= Qn / (K0 - K1):
        Fe0, yielding, r = K0 * u0, False, 0.0
    else:
        Fe0, yielding, r = K1 * u0 + s0 * Qn, True, s0
    e = 0.0
    P0 = Fe0 + s0 * f
    if abs(Fe0) <= f:  # the sliders hold the rubber: no motion
        u_out[:] = u0
        v_out[:] = 0.0
        return ramp
    t = ramp * 2.0 * f / abs(P0) if ramp > 0.0 else 0.0
    t_slip = t
    u, v, s = u0, 0.0, -s0
    if yielding and r != s:
        yielding, e = False, Fe0 - K0 * u0
    k = 0
    sig = 0.5 * gam
    for _ in range(10_000):
        kappa = K1 if yielding else K0
        off = r * Qn if yielding else e
        if t < ramp:
            b1 = -P0 / ramp
            b0 = P0 * (1.0 - t / ramp) - off - s * f
            span = ramp - t
        else:
            b1, b0, span = 0.0, -off - s * f, math.inf
        A1 = b1 / kappa
        A0 = (b0 - gam * A1) / kappa
        y0, yv0 = u - A0, v - A1
        w2 = kappa - sig * sig
        tau_v = _velocity_zero(A0, A1, y0, yv0, sig, w2, kappa, s, span)
        tau_end, kind = (tau_v, 1) if tau_v < math.inf else (span, 0)
        if not yielding:
            u_y = (s * Qn - e) / (K0 - K1)
            if s * (u - u_y) >= 0.0:
                tau_end, kind = 0.0, 2
            elif tau_end < math.inf:
                if s * (_at(tau_end, A0, A1, y0, yv0, sig, w2, kappa)[0] - u_y) >= 0.0:
                    tau_end, kind = _crossing(A0, A1, y0, yv0, sig, w2, kappa, u_y, s, tau_end), 2
            else:  # creeping towards an equilibrium (over-damped): does it reach the yield line?
                if s * (A0 - u_y) > 0.0:
                    tau_end = 1.0
                    while s * (_at(tau_end, A0, A1, y0, yv0, sig, w2, kappa)[0] - u_y) < 0.0:
                        tau_end *= 2.0
                    tau_end, kind = _crossing(A0, A1, y0, yv0, sig, w2, kappa, u_y, s, tau_end), 2
        T = t - t_slip
        k_end = ns if not tau_end < math.inf else min(ns, max(k, int(math.ceil((T + tau_end) / dt - 1e-9))))
        _fill(u_out, v_out, k, k_end, T, dt, A0, A1, y0, yv0, sig, w2, kappa)
        k = k_end
        if k >= ns or not tau_end < math.inf:
            break
        u, v = _at(tau_end, A0, A1, y0, yv0, sig, w2, kappa)
        t = ramp if kind == 0 else t + tau_end
        if kind == 2:
            yielding, r = True, s
            continue
        if kind == 0:
            continue
        v = 0.0
        Fe = K1 * u + r * Qn if yielding else K0 * u + e
        p = P0 * (1.0 - t / ramp) if t < ramp else 0.0
        g = p - Fe
        if abs(g) <= f:  # sticks
            t_b = ramp * (1.0 - (Fe - s0 * f) / P0) if t < ramp else math.inf
            if not (t < t_b < ramp):
                u_out[k:] = u
                v_out[k:] = 0.0
                break
            k_end = min(ns, max(k, int(math.ceil((t_b - t_slip) / dt - 1e-9))))
            u_out[k:k_end] = u
            v_out[k:k_end] = 0.0
            k = k_end
            t, g = t_b, -s0
        s_new = 1.0 if g > 0 else -1.0
        if yielding and r != s_new:
            yielding, e = False, Fe - K0 * u
        s = s_new
    return t_slip


@nb.njit(cache=True, nogil=True)
def _release_batch(X, n, u0, ramp, dt, u_out, v_out, delay):
    for c in range(X.shape[0]):
        K0, K1, Qn = n * X[c, 0], n * X[c, 1], n * X[c, 2]
        delay[c] = _release_one(K0, K1, Qn, X[c, 3], 2.0 * X[c, 4] * math.sqrt(K0), u0, ramp, dt,
                                u_out[c], v_out[c])


@nb.njit(cache=True, nogil=True)
def _distance_batch(X, n, u0, ramp, dt, ref_u, ref_v, out):
    u = np.empty(ref_u.size)
    v = np.empty(ref_u.size)
    delay = np.empty(1)
    for c in range(X.shape[0]):
        _release_batch(X[c:c + 1], n, u0, ramp, dt, u[None], v[None], delay)
        su = 0.0
        sv = 0.0
        for k in range(u.size):
            su += (u[k] - ref_u[k]) ** 2
            sv += (v[k] - ref_v[k]) ** 2
        out[c, 0] = su
        out[c, 1] = sv


def _checked(what, X, u0, ramp_s, dt, n_samples, n_bearings) -> np.ndarray:
    X = np.ascontiguousarray(np.atleast_2d(X), dtype=float)
    if X.ndim != 2 or X.shape[1] != 5:
        raise ConfigError(f"{what}: X must have shape (n, 5), got {X.shape}")
    if not np.all(np.isfinite(X)) or np.any(X[:, :3] <= 0) or np.any(X[:, 3:] < 0) or np.any(X[:, 1] >= X[:, 0]):
        raise ConfigError(f"{what}: every row needs finite k0/m > k1/m > 0, Q/m > 0, μN/m ≥ 0, ζ ≥ 0")
    for name, value, ok in (("u0", u0, u0 != 0), ("ramp_s", ramp_s, ramp_s >= 0), ("dt", dt, dt > 0),
                            ("n_samples", n_samples, n_samples >= 1), ("n_bearings", n_bearings, n_bearings >= 1)):
        if not (math.isfinite(value) and ok):
            raise ConfigError(f"{what}: {name} = {value!r} is out of range")
    return X


def release_response(X: np.ndarray, u0: float, ramp_s: float, dt: float, n_samples: int,
                     n_bearings: int = 16) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact displacement and velocity of the released rigid block for a batch of candidates.

    Parameters
    ----------
    X : ndarray, shape (n_candidates, 5)
        Rows ``[k0/m, k1/m, Q/m, μN/m, ζ]``: per-bearing stiffnesses [1/s²] and strength [m/s²]
        over the mass, total friction force over the mass [m/s²], damping ratio on ``n k0``.
    u0 : float
        Push displacement at release [m].
    ramp_s : float
        Duration of the linear fall of the push load [s] (0: instantaneous).
    dt : float
        Output sampling interval [s]; sample k is at ``k·dt`` after the slip onset.
    n_samples : int
    n_bearings : int

    Returns
    -------
    u, v : ndarray, shape (n_candidates, n_samples)
        Displacement [m] and velocity [m/s].
    delay : ndarray, shape (n_candidates,)
        Slip onset after the start of the release [s].
    """
    X = _checked("release_response", X, u0, ramp_s, dt, n_samples, n_bearings)
    u = np.empty((X.shape[0], int(n_samples)))
    v = np.empty_like(u)
    delay = np.empty(X.shape[0])
    _release_batch(X, float(n_bearings), float(u0), float(ramp_s), float(dt), u, v, delay)
    return u, v, delay


def release_distance(X: np.ndarray, u0: float, ramp_s: float, dt: float, ref_u: np.ndarray, ref_v: np.ndarray,
                     n_bearings: int = 16) -> np.ndarray:
    """Squared distances ``Σ_k (u_k − ref_u_k)²``, ``Σ_k (v_k − ref_v_k)²`` of each candidate's
    response (sampled as in :func:`release_response`) from reference histories.

    The reduction a least-squares fitness needs, without materialising the histories of a
    population (large temporary arrays are what a worker process pays most for).

    Parameters
    ----------
    X, u0, ramp_s, dt, n_bearings
        As in :func:`release_response`.
    ref_u, ref_v : ndarray, shape (n_samples,)
        Reference displacement [m] and velocity [m/s] on the same time axis.

    Returns
    -------
    ndarray, shape (n_candidates, 2)
        [m²], [m²/s²].
    """
    ref_u = np.ascontiguousarray(ref_u, dtype=float)
    ref_v = np.ascontiguousarray(ref_v, dtype=float)
    if ref_u.ndim != 1 or ref_u.shape != ref_v.shape:
        raise ConfigError(f"release_distance: references {ref_u.shape}, {ref_v.shape} must be one shape (n_samples,)")
    X = _checked("release_distance", X, u0, ramp_s, dt, ref_u.size, n_bearings)
    out = np.empty((X.shape[0], 2))
    _distance_batch(X, float(n_bearings), float(u0), float(ramp_s), float(dt), ref_u, ref_v, out)
    return out
