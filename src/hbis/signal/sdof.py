"""Exact response of linear single-degree-of-freedom oscillators to a sampled acceleration.

Every oscillator obeys, relative to its support,

    ü + 2ζω u̇ + ω² u = −ü_g(t),        from rest at t = 0,

with ü_g linear between the samples (first-order hold).  Over one step h the state
x = (u, u̇) advances exactly by the closed-form transition matrix and the exact load terms
of a linearly varying load (the recurrence of Nigam & Jennings, 1969, in real form):

    x_{k+1} = A x_k + B₀ p_k + B₁ p_{k+1},        p = −ü_g,

A = e^{Fh} of F = [[0, 1], [−ω², −2ζω]], B₀ = G₀ − G₁, B₁ = G₁ with G₀ = F⁻¹(A − I)b,
G₁ = F⁻¹(G₀/h − b), b = (0, 1).  The oscillators are batched: one compiled loop over time
per (ω, ζ), so thousands of them (the candidates × modes of a CMA-ES generation of stage 2,
or every period of a response spectrum) cost one call.

Three uses, one recurrence:

* :func:`sdof_histories` keeps u, u̇ and ü at every sample;
* :func:`modal_squared_errors` superposes the modes of each candidate into channel velocities
  and accelerations and keeps only their squared errors against measured histories (the
  stage-2 fitness of a CMA-ES generation, without a history of any candidate in memory);
* :func:`sdof_peaks` keeps only the peaks of |u|, |u̇| and |ü + ü_g| over the samples, and
  over the free vibration after the record (the ground acceleration returns linearly to zero
  over one more step, then the oscillator rings freely; its largest excursion is found in
  closed form from the final state, so long periods are not truncated by the record length).
  It stores no history, so a spectrum of any number of periods of a long record fits in memory.

Accuracy.  The coefficients are evaluated in closed form; for ωh ≪ 1 the load terms lose
about ε/(ωh)² relative to round-off ε (cancellation in G₀, G₁), e.g. 2·10⁻¹¹ at T = 10 s,
h = 0.01 s — far below the 10⁻⁶ to which the spectra are checked against scipy's
first-order-hold ``lsim`` (measured errors: ``docs/earthquake.md``).

Inputs are checked by :func:`check_signal`, which raises :class:`~hbis.errors.RecordError`
for every bad acceleration or time step, whoever calls.  This module imports numba (the
package ``hbis.signal`` imports it only when one of these names is first read).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from hbis.errors import RecordError

__all__ = ["check_signal", "foh_matrices", "modal_squared_errors", "sdof_histories", "sdof_peaks"]


def check_signal(acc, dt: float, what: str = "ground acceleration") -> np.ndarray:
    """The acceleration as a float array, after checking it and the time step.

    Parameters
    ----------
    acc : array_like, shape (n,)
        Acceleration samples (m/s²), n ≥ 2, all finite.
    dt : float
        Time step (s), finite and > 0.
    what : str
        What the signal is, for the message (e.g. ``"base acceleration"``).

    Returns
    -------
    numpy.ndarray, shape (n,)

    Raises
    ------
    RecordError
        The array is not 1-D with ≥ 2 samples, holds NaN or inf, or dt is not finite and > 0.
    """
    a = np.asarray(acc, dtype=float)
    if a.ndim != 1 or a.size < 2:
        raise RecordError(f"{what} must be a 1-D array of >= 2 samples, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise RecordError(f"{what} holds non-finite samples (NaN or inf)")
    try:
        ok = math.isfinite(dt) and dt > 0
    except TypeError:
        ok = False
    if not ok:
        raise RecordError(f"time step dt = {dt!r} s must be finite and > 0")
    return a


def foh_matrices(omega: np.ndarray, zeta: np.ndarray, h: float):
    """Exact one-step matrices of ``ü + 2ζω u̇ + ω² u = p`` with p linear over the step.

    ``x_{k+1} = A x_k + B0 p_k + B1 p_{k+1}`` with x = (u, u̇).

    Parameters
    ----------
    omega : ndarray
        Circular frequencies ω (rad/s), > 0.
    zeta : ndarray
        Damping ratios, 0 ≤ ζ < 1 (underdamped), broadcastable to ``omega``.
    h : float
        Time step (s).

    Returns
    -------
    A : ndarray, shape omega.shape + (2, 2)
    B0, B1 : ndarray, shape omega.shape + (2,)
        B0 = G0 − G1 (s² for u, s for u̇ per m/s² of p) and B1 = G1.
    """
    wd = omega * np.sqrt(1 - zeta**2)
    e = np.exp(-zeta * omega * h)
    c, s = np.cos(wd * h), np.sin(wd * h)
    zw = zeta * omega
    A = np.empty(omega.shape + (2, 2))
    A[..., 0, 0] = e * (c + zw * s / wd)
    A[..., 0, 1] = e * s / wd
    A[..., 1, 0] = -e * omega**2 * s / wd
    A[..., 1, 1] = e * (c - zw * s / wd)
    w2 = omega**2
    # G0 = F^-1 (A - I) b, G1 = F^-1 (G0/h - b), b = (0, 1), F^-1 = [[-2ζ/ω, -1/ω²], [1, 0]]
    g0q = (-2 * zw * A[..., 0, 1] - (A[..., 1, 1] - 1)) / w2
    g0v = A[..., 0, 1]
    g1q = (-2 * zw * g0q / h - (g0v / h - 1)) / w2
    g1v = g0q / h
    B1 = np.stack([g1q, g1v], axis=-1)
    B0 = np.stack([g0q - g1q, g0v - g1v], axis=-1)
    return A, B0, B1


@numba.njit(inline="always")
def _step(a00, a01, a10, a11, b0q, b0v, b1q, b1v, qk, vk, pk, pn):  # pragma: no cover - compiled
    """One exact step: the state (u, u̇) at the next sample."""
    qn = a00 * qk + a01 * vk + b0q * pk + b1q * pn
    vn = a10 * qk + a11 * vk + b0v * pk + b1v * pn
    return qn, vn


@numba.njit(cache=True)
def _histories(A, B0, B1, c, k2, p, q, v, a):  # pragma: no cover - compiled
    """q, v and the relative acceleration a = p − c v − k2 q of each series (c = 2ζω, k2 = ω²)."""
    n_series, n_t = q.shape
    for s in range(n_series):
        a00, a01, a10, a11 = A[s, 0, 0], A[s, 0, 1], A[s, 1, 0], A[s, 1, 1]
        b0q, b0v, b1q, b1v = B0[s, 0], B0[s, 1], B1[s, 0], B1[s, 1]
        cs, ks = c[s], k2[s]
        qk = 0.0
        vk = 0.0
        q[s, 0] = 0.0
        v[s, 0] = 0.0
        a[s, 0] = p[0]
        for k in range(n_t - 1):
            qn, vn = _step(a00, a01, a10, a11, b0q, b0v, b1q, b1v, qk, vk, p[k], p[k + 1])
            q[s, k + 1] = qn
            v[s, k + 1] = vn
            a[s, k + 1] = p[k + 1] - cs * vn - ks * qn
            qk = qn
            vk = vn


@numba.njit(cache=True, nogil=True)
def _modal_sse(A, B0, B1, c, k2, W, p, vm, am, sse_v, sse_a):  # pragma: no cover - compiled
    """Σ_t Σ_ch (Σ_n W q̇_n − vm)² and the same for the relative accelerations, per candidate.

    Arrays are (…, B) with the candidates last, so that each step runs over the candidates in
    one vectorised loop."""
    n_ch, n_m, n_b = W.shape
    n_t = p.size
    q = np.zeros((n_m, n_b))
    v = np.zeros((n_m, n_b))
    wc = W * c.reshape(1, n_m, n_b)  # q̈_n = p − c_n v_n − k2_n q_n: a_ch = p Σ_n W − Σ_n W (c v + k2 q)
    wk = W * k2.reshape(1, n_m, n_b)
    ws = W.sum(axis=1)
    ev = np.zeros(n_b)
    ea = np.zeros(n_b)
    vc = np.empty(n_b)
    ac = np.empty(n_b)
    for ch in range(n_ch):  # from rest: v = 0 and q̈_n = p[0] at t = 0
        for b in range(n_b):
            ev[b] += vm[ch, 0] ** 2
            ea[b] += (ws[ch, b] * p[0] - am[ch, 0]) ** 2
    for k in range(n_t - 1):
        pk = p[k]
        pn = p[k + 1]
        for n in range(n_m):
            for b in range(n_b):
                q[n, b], v[n, b] = _step(A[0, 0, n, b], A[0, 1, n, b], A[1, 0, n, b], A[1, 1, n, b], B0[0, n, b],
                                         B0[1, n, b], B1[0, n, b], B1[1, n, b], q[n, b], v[n, b], pk, pn)
        for ch in range(n_ch):
            for b in range(n_b):
                vc[b] = -vm[ch, k + 1]
                ac[b] = ws[ch, b] * pn - am[ch, k + 1]
            for n in range(n_m):
                for b in range(n_b):
                    vc[b] += W[ch, n, b] * v[n, b]
                    ac[b] -= wc[ch, n, b] * v[n, b] + wk[ch, n, b] * q[n, b]
            for b in range(n_b):
                ev[b] += vc[b] ** 2
                ea[b] += ac[b] ** 2
    sse_v[:] = ev
    sse_a[:] = ea


@numba.njit(cache=True)
def _peaks(A, B0, B1, cu, cv, p, peaks, final):  # pragma: no cover - compiled
    n_series = A.shape[0]
    n_t = p.size
    for s in range(n_series):
        a00, a01, a10, a11 = A[s, 0, 0], A[s, 0, 1], A[s, 1, 0], A[s, 1, 1]
        b0q, b0v, b1q, b1v = B0[s, 0], B0[s, 1], B1[s, 0], B1[s, 1]
        qk = 0.0
        vk = 0.0
        pu = 0.0
        pv = 0.0
        pa = 0.0
        for k in range(n_t - 1):
            qn, vn = _step(a00, a01, a10, a11, b0q, b0v, b1q, b1v, qk, vk, p[k], p[k + 1])
            pu = max(pu, abs(qn))
            pv = max(pv, abs(vn))
            pa = max(pa, abs(cu[s] * qn + cv[s] * vn))
            qk = qn
            vk = vn
        peaks[s, 0] = pu
        peaks[s, 1] = pv
        peaks[s, 2] = pa
        final[s, 0] = qk
        final[s, 1] = vk


def sdof_histories(omega, zeta, acc: np.ndarray, dt: float):
    """Relative response histories of a batch of oscillators, from rest.

    Parameters
    ----------
    omega : ndarray
        Circular frequencies ω (rad/s), > 0, any shape.
    zeta : ndarray
        Damping ratios, 0 ≤ ζ < 1, same shape as ``omega``.
    acc : ndarray, shape (n,)
        Support (ground or base) acceleration ü_g (m/s²), sample k at t = k·dt, checked by the
        caller (:func:`check_signal`).
    dt : float
        Time step (s).

    Returns
    -------
    u, v, a : ndarray, shape omega.shape + (n,)
        Relative displacement (m), velocity (m/s) and acceleration ü (m/s²) at the samples;
        the absolute acceleration is ``a + acc``.
    """
    omega = np.asarray(omega, dtype=float)
    zeta = np.asarray(zeta, dtype=float)
    A, B0, B1 = foh_matrices(omega, zeta, dt)
    shape = omega.shape
    n_t = acc.size
    S = int(np.prod(shape))
    q, v, a = (np.empty((S, n_t)) for _ in range(3))
    p = -np.ascontiguousarray(acc, dtype=float)
    c, k2 = (2 * (zeta * omega)).reshape(S), (omega**2).reshape(S)
    _histories(A.reshape(S, 2, 2), B0.reshape(S, 2), B1.reshape(S, 2), c, k2, p, q, v, a)
    return q.reshape(shape + (n_t,)), v.reshape(shape + (n_t,)), a.reshape(shape + (n_t,))


def modal_squared_errors(omega, zeta, W, acc: np.ndarray, dt: float, v_measured: np.ndarray,
                         a_measured: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Squared errors of modal superpositions against measured channels, per candidate.

    Channel ``c`` of candidate ``b`` is ``v_c = Σ_n W[b, c, n] u̇_n`` (velocity) and
    ``a_c = Σ_n W[b, c, n] ü_n`` (relative acceleration), ``u_n`` the response from rest of the
    oscillator (``omega[b, n]``, ``zeta[b, n]``) to ``acc``, as :func:`sdof_histories` gives it.
    No history is kept, so the cost of a batch is its oscillators' steps alone.

    Parameters
    ----------
    omega, zeta : ndarray, shape (B, N)
        Circular frequencies (rad/s) and damping ratios of each candidate's N oscillators.
    W : ndarray, shape (B, C, N)
        Weights of the oscillators in the C channels (for stage 2: modes times participations).
    acc : ndarray, shape (n,)
        Support acceleration (m/s²), checked by the caller (:func:`check_signal`).
    dt : float
        Time step (s).
    v_measured, a_measured : ndarray, shape (C, n)
        Measured channel velocities (m/s) and accelerations (m/s²).

    Returns
    -------
    sse_v, sse_a : ndarray, shape (B,)
        ``Σ_c Σ_k (v_c − v_measured)²`` [m²/s²] and the same for the accelerations [m²/s⁴].
    """
    omega = np.asarray(omega, dtype=float)
    zeta = np.asarray(zeta, dtype=float)
    A, B0, B1 = foh_matrices(omega, zeta, dt)
    n_b = omega.shape[0]
    sse_v, sse_a = np.empty(n_b), np.empty(n_b)
    t = lambda x, axes: np.ascontiguousarray(np.transpose(x, axes))  # noqa: E731 - candidates last
    _modal_sse(t(A, (2, 3, 1, 0)), t(B0, (2, 1, 0)), t(B1, (2, 1, 0)), t(2 * zeta * omega, (1, 0)),
               t(omega**2, (1, 0)), t(np.asarray(W, dtype=float), (1, 2, 0)), -np.ascontiguousarray(acc, dtype=float),
               np.ascontiguousarray(v_measured, dtype=float), np.ascontiguousarray(a_measured, dtype=float), sse_v,
               sse_a)
    return sse_v, sse_a


def sdof_peaks(omega, zeta, acc: np.ndarray, dt: float, free_vibration: bool = True):
    """Peaks of |u|, |u̇| and |ü + ü_g| of a batch of oscillators, from rest.

    Parameters
    ----------
    omega : array_like, shape (m,)
        Circular frequencies ω (rad/s), > 0.
    zeta : float or array_like, shape (m,)
        Damping ratios, 0 ≤ ζ < 1.
    acc : ndarray, shape (n,)
        Ground acceleration ü_g (m/s²), checked by the caller (:func:`check_signal`).
    dt : float
        Time step (s).
    free_vibration : bool
        Include what follows the record: ü_g returns linearly to zero over one more step, then
        the free vibration, whose largest excursion is found in closed form (default); if
        False, the peaks are over the samples of the record only.

    Returns
    -------
    sd, sv, sa : ndarray, shape (m,)
        Peak relative displacement (m), relative velocity (m/s) and absolute acceleration
        ü + ü_g = −2ζω u̇ − ω² u (m/s²).
    """
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    zeta = np.broadcast_to(np.asarray(zeta, dtype=float), omega.shape)
    p = -np.ascontiguousarray(acc, dtype=float)
    if free_vibration:
        p = np.append(p, 0.0)
    A, B0, B1 = foh_matrices(omega, zeta, dt)
    peaks = np.empty((omega.size, 3))
    final = np.empty((omega.size, 2))
    _peaks(A, B0, B1, -(omega**2), -2.0 * zeta * omega, p, peaks, final)
    if free_vibration:
        u, v = final[:, 0], final[:, 1]
        wd = omega * np.sqrt(1.0 - zeta * zeta)
        lam = -zeta * omega + 1j * wd
        # complex modal coordinate of the final state: u = 2 Re q, u̇ = 2 Re λq
        q = 0.5 * u - 0.5j * (v + zeta * omega * u) / wd
        for j, c in enumerate((1.0, lam, lam * lam)):
            peaks[:, j] = np.maximum(peaks[:, j], _free_peak(c * q, lam))
    return peaks[:, 0], peaks[:, 1], peaks[:, 2]


def _free_peak(p: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """max over t ≥ 0 of |2 Re(p e^{λt})|, the free vibration that starts from p (elementwise).

    2 Re(p e^{λt}) = 2|p| e^{−σt} cos(ω_D t + φ) with σ = −Re λ, ω_D = Im λ, φ = arg p.
    Its extrema are at ω_D t + φ = −atan(σ/ω_D) + kπ and decay; the largest excursion is
    at t = 0 or at the first extremum after it.
    """
    sigma, omega_d = -lam.real, lam.imag
    amp, phi = np.abs(p), np.angle(p)
    theta0 = -np.arctan2(sigma, omega_d)
    k = np.ceil((phi - theta0) / np.pi)
    t1 = (theta0 + k * np.pi - phi) / omega_d
    first = 2.0 * amp * np.exp(-sigma * t1) * np.abs(np.cos(omega_d * t1 + phi))
    return np.maximum(2.0 * np.abs(p.real), first)
