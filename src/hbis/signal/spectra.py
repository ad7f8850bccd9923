"""Fourier amplitude spectra with peak picking (Sec 1.4.1) and logarithmic decrement (Eq 1.1)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import find_peaks

from hbis.errors import RecordError

__all__ = ["fourier_amplitude", "spectral_peaks", "LogDecrement", "log_decrement"]


def fourier_amplitude(x, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided Fourier amplitude spectrum |X(f)| = dt·|Σ x_k e^{−2πifkdt}|.

    Returns
    -------
    freq : numpy.ndarray
        Frequencies (Hz).
    amplitude : numpy.ndarray
        Amplitudes (unit of ``x`` × s).
    """
    x = np.asarray(x, dtype=float)
    if x.size < 2:
        raise RecordError("a Fourier spectrum needs at least 2 samples")
    return np.fft.rfftfreq(x.size, dt), dt * np.abs(np.fft.rfft(x))


def spectral_peaks(freq, amplitude, *, n: int = 4, f_min: float = 0.0, prominence: float = 0.05):
    """Frequencies of the ``n`` most prominent peaks of a spectrum, ascending.

    Parameters
    ----------
    freq, amplitude : array_like
        A spectrum from :func:`fourier_amplitude`.
    n : int
        Number of peaks.
    f_min : float
        Ignore frequencies below this (Hz).
    prominence : float
        Minimum prominence as a fraction of the largest amplitude above f_min.
    """
    freq = np.asarray(freq, dtype=float)
    amp = np.asarray(amplitude, dtype=float)
    keep = freq >= f_min
    f, a = freq[keep], amp[keep]
    idx, props = find_peaks(a, prominence=prominence * a.max())
    best = idx[np.argsort(props["prominences"])[::-1][:n]]
    return np.sort(f[best])


@dataclass(frozen=True)
class LogDecrement:
    """Damped period and equivalent damping from two successive peaks (Eq 1.1).

    Attributes
    ----------
    period_s : float
        Time between the two peaks (damped period T_1D, s).
    delta : float
        Logarithmic decrement ln(u_i / u_{i+1}) (Eq 1.1a).
    zeta_approx, zeta_exact : float
        δ/2π (Eq 1.1b) and δ/√(4π² + δ²) (Eq 1.1c).
    """

    period_s: float
    delta: float
    zeta_approx: float
    zeta_exact: float


def log_decrement(x, dt: float, *, sign: int = 1, from_start: bool = False) -> LogDecrement:
    """Logarithmic decrement of the first two peaks of a free vibration.

    Parameters
    ----------
    x : array_like
        Free-vibration history about its equilibrium (e.g. displacement − u_res).
    dt : float
        Time step (s).
    sign : {1, -1}
        1 for positive peaks (maxima), −1 for negative ones.
    from_start : bool
        Count the first sample as the first peak: a release from a displaced
        rest (u(0) = u0, Table 1.2) starts on a peak that has no left side.
    """
    y = sign * np.asarray(x, dtype=float)
    idx, _ = find_peaks(y, prominence=0.05 * np.max(np.abs(y)))
    if from_start:
        idx = np.concatenate([[0], idx])
    idx = idx[y[idx] > 0]
    if idx.size < 2:
        raise RecordError("fewer than two peaks of that sign: no logarithmic decrement")
    u1, u2 = y[idx[0]], y[idx[1]]
    delta = float(np.log(u1 / u2))
    return LogDecrement(
        period_s=float((idx[1] - idx[0]) * dt),
        delta=delta,
        zeta_approx=delta / (2 * np.pi),
        zeta_exact=delta / float(np.sqrt(4 * np.pi**2 + delta**2)),
    )
