"""Elastic response spectra of a ground acceleration, exact for piecewise-linear input.

The linear single-degree-of-freedom oscillator, relative to the ground,

    ü + 2ζω u̇ + ω² u = −ü_g(t),

is integrated exactly between samples with ü_g interpolated linearly (the recurrence of
Nigam & Jennings, 1969).  Written in the complex modal coordinate q of the eigenvalue
λ = −ζω + iω√(1−ζ²) (``u = 2 Re q``, ``u̇ = 2 Re λq``), the recurrence is first order,

    q_{k+1} = e^{λh} q_k + γ [(E₁ − E₂/h) ü_{g,k} + (E₂/h) ü_{g,k+1}],
    γ = i / (2ω_D),  E₁ = (e^{λh} − 1)/λ,  E₂ = (e^{λh} − 1 − λh)/λ²,

which is evaluated with :func:`scipy.signal.lfilter` (compiled, numerically stable for
a first-order recursion) for every period.  The absolute acceleration is
``ü + ü_g = −2ζω u̇ − ω² u = 2 Re λ²q``.

Peaks are taken over the samples of the record *and* over the free vibration that
follows it: the ground acceleration returns linearly to zero over one more step and
the oscillator then rings freely; the largest free-vibration excursion is found in
closed form (so long periods are not truncated by the record length).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from hbis.errors import ModelError, RecordError

__all__ = ["ResponseSpectrum", "response_spectrum", "sdof_response"]


@dataclass(frozen=True)
class ResponseSpectrum:
    """Elastic response spectrum of one record at one damping ratio.

    Attributes
    ----------
    periods : numpy.ndarray, shape (m,)
        Natural periods T (s); T = 0 is the rigid oscillator (SD = 0, PSA = SA = PGA).
    zeta : float
        Damping ratio (fraction of critical).
    sd : numpy.ndarray
        Spectral displacement max|u| (m).
    psv : numpy.ndarray
        Pseudo-velocity ω·SD (m/s).
    psa : numpy.ndarray
        Pseudo-acceleration ω²·SD (m/s²).
    sv : numpy.ndarray
        Peak relative velocity max|u̇| (m/s).
    sa : numpy.ndarray
        Peak absolute acceleration max|ü + ü_g| (m/s²).
    name : str
        Name of the record.
    """

    periods: np.ndarray
    zeta: float
    sd: np.ndarray
    psv: np.ndarray
    psa: np.ndarray
    sv: np.ndarray
    sa: np.ndarray
    name: str = ""


def response_spectrum(acc, dt: float, periods, zeta: float = 0.05, name: str = "") -> ResponseSpectrum:
    """Elastic response spectrum of a ground acceleration (exact piecewise-linear input).

    Parameters
    ----------
    acc : array_like, shape (n,)
        Ground acceleration ü_g (m/s²), sample k at time k·dt; the oscillator is at rest
        at t = 0.
    dt : float
        Time step (s).
    periods : array_like, shape (m,)
        Natural periods (s), ≥ 0.
    zeta : float
        Damping ratio, 0 ≤ ζ < 1.
    name : str
        Record name carried into the result.

    Returns
    -------
    ResponseSpectrum
    """
    acc = _check_acc(acc, dt)
    periods = np.atleast_1d(np.asarray(periods, dtype=float))
    if periods.ndim != 1 or not np.all(np.isfinite(periods)) or np.any(periods < 0.0):
        raise ModelError(f"periods must be a 1-D array of finite values >= 0, got {periods!r}")
    _check_zeta(zeta)

    padded = np.append(acc, 0.0)
    pga = float(np.max(np.abs(acc)))
    sd = np.zeros(periods.size)
    sv = np.zeros(periods.size)
    sa = np.full(periods.size, pga)
    for i, period in enumerate(periods):
        if period == 0.0:
            continue
        lam, q = _modal_history(padded, dt, 2.0 * np.pi / period, zeta)
        peaks = []
        for c in (1.0, lam, lam * lam):
            y = 2.0 * (c * q).real
            peaks.append(max(float(np.max(np.abs(y))), _free_peak(c * q[-1], lam)))
        sd[i], sv[i], sa[i] = peaks
    omega = np.divide(2.0 * np.pi, periods, out=np.zeros_like(periods), where=periods > 0.0)
    psa = np.where(periods > 0.0, omega**2 * sd, pga)
    return ResponseSpectrum(periods, float(zeta), sd, omega * sd, psa, sv, sa, name)


def sdof_response(acc, dt: float, period: float, zeta: float = 0.05):
    """Relative displacement and velocity histories of one oscillator at the samples.

    Parameters
    ----------
    acc : array_like, shape (n,)
        Ground acceleration (m/s²), the oscillator at rest at t = 0.
    dt : float
        Time step (s).
    period : float
        Natural period (s), > 0.
    zeta : float
        Damping ratio, 0 ≤ ζ < 1.

    Returns
    -------
    u, v : numpy.ndarray, shape (n,)
        Relative displacement (m) and velocity (m/s) at t = k·dt.
    """
    acc = _check_acc(acc, dt)
    _check_zeta(zeta)
    if not (np.isfinite(period) and period > 0.0):
        raise ModelError(f"period must be > 0 s, got {period!r}")
    lam, q = _modal_history(acc, dt, 2.0 * np.pi / period, zeta)
    return 2.0 * q.real, 2.0 * (lam * q).real


def _modal_history(acc: np.ndarray, dt: float, omega: float, zeta: float):
    """Eigenvalue λ and the complex modal coordinate q_k (u = 2 Re q) at every sample."""
    omega_d = omega * np.sqrt(1.0 - zeta * zeta)
    lam = complex(-zeta * omega, omega_d)
    z = lam * dt
    mu = np.exp(z)
    e1 = dt * _phi1(z)  # (e^z − 1)/λ
    e2_over_h = dt * _phi2(z)  # (e^z − 1 − z)/(λ² h)
    gamma = 1j / (2.0 * omega_d)
    c_prev = gamma * (e1 - e2_over_h)
    c_next = gamma * e2_over_h
    # q_k = μ q_{k-1} + c_prev a_{k-1} + c_next a_k, with q_0 = 0 (zi cancels c_next·a_0).
    q, _ = lfilter([c_next, c_prev], [1.0, -mu], acc, zi=[-c_next * acc[0]])
    return lam, q


def _phi1(z: complex) -> complex:
    """(e^z − 1)/z without cancellation for small |z|."""
    return np.expm1(z) / z if abs(z) > 1e-8 else 1.0 + z / 2.0


def _phi2(z: complex) -> complex:
    """(e^z − 1 − z)/z² without cancellation for small |z| (series below |z| = 0.5)."""
    if abs(z) >= 0.5:
        return (np.expm1(z) - z) / (z * z)
    term, total = 0.5 + 0j, 0.5 + 0j  # z^k/(k+2)!
    for k in range(1, 25):
        term *= z / (k + 2)
        total += term
    return total


def _free_peak(p: complex, lam: complex) -> float:
    """max over t ≥ 0 of |2 Re(p e^{λt})|, the free vibration that starts from p.

    2 Re(p e^{λt}) = 2|p| e^{−σt} cos(ω_D t + φ) with σ = −Re λ, ω_D = Im λ, φ = arg p.
    Its extrema are at ω_D t + φ = −atan(σ/ω_D) + kπ and decay; the largest excursion is
    at t = 0 or at the first extremum after it.
    """
    sigma, omega_d = -lam.real, lam.imag
    amp, phi = abs(p), np.angle(p)
    theta0 = -np.arctan2(sigma, omega_d)
    k = np.ceil((phi + np.arctan2(sigma, omega_d)) / np.pi)
    t1 = (theta0 + k * np.pi - phi) / omega_d
    first = 2.0 * amp * np.exp(-sigma * t1) * abs(np.cos(omega_d * t1 + phi))
    return max(2.0 * abs(p.real), float(first))


def _check_acc(acc, dt: float) -> np.ndarray:
    acc = np.asarray(acc, dtype=float)
    if acc.ndim != 1 or acc.size < 2:
        raise RecordError(f"ground acceleration must be 1-D with >= 2 samples, got shape {acc.shape}")
    if not np.all(np.isfinite(acc)):
        raise RecordError("ground acceleration holds NaN or inf samples")
    if not (np.isfinite(dt) and dt > 0.0):
        raise RecordError(f"time step must be > 0 s, got dt={dt!r}")
    return acc


def _check_zeta(zeta: float) -> None:
    if not (np.isfinite(zeta) and 0.0 <= zeta < 1.0):
        raise ModelError(f"damping ratio must satisfy 0 <= zeta < 1, got {zeta!r}")
