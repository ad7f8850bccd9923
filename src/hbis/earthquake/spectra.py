"""Elastic response spectra of a ground acceleration, exact for piecewise-linear input.

The linear single-degree-of-freedom oscillator, relative to the ground,

    ü + 2ζω u̇ + ω² u = −ü_g(t),

is integrated exactly between samples with ü_g interpolated linearly (the recurrence of
Nigam & Jennings, 1969), all periods of a record in one compiled call
(:mod:`hbis.signal.sdof`, the same recurrence as the stage-2 identification).  The absolute
acceleration is ``ü + ü_g = −2ζω u̇ − ω² u``.

Peaks are taken over the samples of the record *and* over the free vibration that
follows it: the ground acceleration returns linearly to zero over one more step and
the oscillator then rings freely; the largest free-vibration excursion is found in
closed form (so long periods are not truncated by the record length).

Bad input: a malformed acceleration or time step raises :class:`~hbis.errors.RecordError`
(:func:`hbis.signal.sdof.check_signal`), bad periods or damping :class:`~hbis.errors.ModelError`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hbis.errors import ModelError
from hbis.signal.sdof import check_signal, sdof_histories, sdof_peaks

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
    acc = check_signal(acc, dt)
    periods = np.atleast_1d(np.asarray(periods, dtype=float))
    if periods.ndim != 1 or not np.all(np.isfinite(periods)) or np.any(periods < 0.0):
        raise ModelError(f"periods must be a 1-D array of finite values >= 0, got {periods!r}")
    _check_zeta(zeta)

    pga = float(np.max(np.abs(acc)))
    sd = np.zeros(periods.size)
    sv = np.zeros(periods.size)
    sa = np.full(periods.size, pga)
    flexible = periods > 0.0
    if np.any(flexible):
        sd[flexible], sv[flexible], sa[flexible] = sdof_peaks(2.0 * np.pi / periods[flexible], zeta, acc, dt)
    omega = np.divide(2.0 * np.pi, periods, out=np.zeros_like(periods), where=flexible)
    psa = np.where(flexible, omega**2 * sd, pga)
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
    acc = check_signal(acc, dt)
    _check_zeta(zeta)
    if not (np.isfinite(period) and period > 0.0):
        raise ModelError(f"period must be > 0 s, got {period!r}")
    u, v, _ = sdof_histories(np.array([2.0 * np.pi / period]), np.array([float(zeta)]), acc, dt)
    return u[0], v[0]


def _check_zeta(zeta: float) -> None:
    if not (np.isfinite(zeta) and 0.0 <= zeta < 1.0):
        raise ModelError(f"damping ratio must satisfy 0 <= zeta < 1, got {zeta!r}")
