"""Derived response: relative motion, low-cut filtering, drifts, e², peaks (Secs 2.5–2.7)."""

from __future__ import annotations

import numpy as np
from scipy.signal import fftconvolve, firwin

from hbis.errors import RecordError
from hbis.signal.baseline import baseline_fit

__all__ = ["relative_to_base", "lowcut_fir", "filtered_refit", "drifts", "e2_percent", "peak_abs"]


def relative_to_base(response: np.ndarray) -> np.ndarray:
    """Relative-to-base response r_i − r_0 of every level (Eq 2.11).

    Parameters
    ----------
    response : numpy.ndarray, shape (n_levels, n)
        Absolute response (acceleration, velocity or displacement), row 0 the base.
    """
    response = np.asarray(response, dtype=float)
    return response - response[0]


def lowcut_fir(x, dt: float, corner_hz: float) -> np.ndarray:
    """Zero-phase FIR low-cut (high-pass) filter.

    A linear-phase (symmetric, odd-length) Hamming-window FIR whose transition
    band is about as wide as the corner (numtaps ≈ 3.3 / (corner·dt)), convolved
    centred, so that its delay is removed exactly (zero phase).  The signal is
    taken as zero outside the given samples: the window holds a motion that
    starts and ends at rest.

    Parameters
    ----------
    x : array_like
        Samples (any unit).
    dt : float
        Time step (s).
    corner_hz : float
        Corner frequency (Hz); the thesis used 0.25–0.30 Hz.
    """
    if not corner_hz > 0 or corner_hz >= 0.5 / dt:
        raise RecordError(f"low-cut corner {corner_hz!r} Hz must lie in (0, {0.5 / dt}) Hz")
    numtaps = int(np.ceil(3.3 / (corner_hz * dt))) | 1
    taps = firwin(numtaps, corner_hz, pass_zero="highpass", fs=1.0 / dt)
    return fftconvolve(np.asarray(x, dtype=float), taps, mode="same")


def filtered_refit(acc, dt: float, corner_hz: float):
    """Low-cut filter a relative acceleration, then refit zero end conditions.

    Filtering violates the end conditions (ringing at the window edges, Sec 2.6.1);
    the filtered acceleration is therefore baseline-fitted again with zero
    acceleration, velocity and displacement at both ends, so that acceleration,
    velocity and displacement stay compatible (trapezoidal integrals of each
    other).

    Returns
    -------
    acc, vel, disp : numpy.ndarray
    """
    f = lowcut_fir(acc, dt, corner_hz)
    a, v, u, _ = baseline_fit(f, dt, u_start=0.0, u_end=0.0, a_start=f[0], a_end=f[-1])
    return a, v, u


def drifts(rel_disp: np.ndarray, story_heights_m) -> np.ndarray:
    """Inter-story drift ratios (u_k − u_{k−1}) / h_k of stories k = 1..N.

    Parameters
    ----------
    rel_disp : numpy.ndarray, shape (N + 1, n)
        Displacements of levels 0..N (m), relative to the base or absolute.
    story_heights_m : sequence of float, length N
        Story heights (m), from the base slab up.
    """
    heights = np.asarray(story_heights_m, dtype=float)
    if heights.shape != (rel_disp.shape[0] - 1,) or np.any(heights <= 0):
        raise RecordError(
            f"story heights {list(heights)} m must be {rel_disp.shape[0] - 1} positive values, "
            "one per story above the base"
        )
    return np.diff(rel_disp, axis=0) / heights[:, None]


def e2_percent(measured, predicted) -> float:
    """Distance e² between measured and predicted displacements, in % (Eq 2.10)."""
    measured = np.asarray(measured, dtype=float)
    predicted = np.asarray(predicted, dtype=float)
    return float(100.0 * np.sum((measured - predicted) ** 2) / np.sum(measured**2))


def peak_abs(x: np.ndarray) -> np.ndarray:
    """Peak absolute value along the last axis."""
    return np.max(np.abs(np.asarray(x, dtype=float)), axis=-1)
