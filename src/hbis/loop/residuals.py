"""Residuals against the state: where a model's error lives, so that a missing effect can be named.

A residual is ``measured − model`` (here the device force, kN). This module computes the state
variables a missing effect shows up in — displacement, velocity, time and distance travelled
since the last reversal —, the residual binned against each of them, its spectrum and its
correlation with measured auxiliary inputs. Nothing here knows a dataset.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy import signal as sps

from hbis.errors import ConfigError

__all__ = [
    "ReversalState",
    "reversal_state",
    "BinnedResidual",
    "binned_residual",
    "residual_spectrum",
    "aux_correlation",
]


@dataclass(frozen=True)
class ReversalState:
    """State of an imposed stroke relative to its last reversal.

    Attributes
    ----------
    u, v : ndarray
        Stroke [m] and its central-difference velocity [m/s].
    direction : ndarray of {-1, +1}
        Direction of motion since the last reversal.
    time_since : ndarray
        Time since the last reversal [s].
    distance_since : ndarray
        Stroke travelled since the last reversal [m] (>= 0).
    tolerance_m : float
        A reversal is declared when the stroke has come back this far from its running extreme.
    """

    u: np.ndarray
    v: np.ndarray
    direction: np.ndarray
    time_since: np.ndarray
    distance_since: np.ndarray
    tolerance_m: float


def reversal_state(u: np.ndarray, dt: float, tolerance_m: float | None = None) -> ReversalState:
    """Direction, time and distance since the last reversal of a stroke.

    Parameters
    ----------
    u : ndarray, shape (n,)
        Stroke [m].
    dt : float
        Time step [s].
    tolerance_m : float, optional
        Return needed to declare a reversal [m]; by default five times the stroke resolution
        (the median non-zero step), so that quantisation noise does not count as reversals.

    Returns
    -------
    ReversalState
        The reversal is placed at the running extreme, so ``distance_since`` counts from it.
    """
    u = np.asarray(u, dtype=float)
    if u.ndim != 1 or u.size < 3:
        raise ConfigError(f"reversal_state: stroke must be 1-D with >= 3 samples, got shape {u.shape}")
    if tolerance_m is None:
        steps = np.abs(np.diff(u))
        steps = steps[steps > 0]
        tolerance_m = 5.0 * float(np.median(steps)) if steps.size else 0.0
    n = u.size
    first = np.flatnonzero(np.abs(u - u[0]) > tolerance_m)
    d0 = 1.0 if not first.size or u[first[0]] > u[0] else -1.0
    reversals = [0]
    d, ext, i_ext = d0, u[0], 0
    for k in range(n):
        if d * (u[k] - ext) > 0:
            ext, i_ext = u[k], k
        elif d * (ext - u[k]) > tolerance_m:
            reversals.append(i_ext)
            d, ext, i_ext = -d, u[k], k
    starts = np.asarray(reversals)
    leg = np.searchsorted(starts, np.arange(n), side="right") - 1
    leg_start = starts[leg]
    direction = d0 * np.where(leg % 2 == 0, 1.0, -1.0)
    return ReversalState(u=u, v=np.gradient(u, dt), direction=direction,
                         time_since=(np.arange(n) - leg_start) * dt,
                         distance_since=np.abs(u - u[leg_start]), tolerance_m=float(tolerance_m))


@dataclass(frozen=True)
class BinnedResidual:
    """Residual binned against one state variable.

    Attributes
    ----------
    variable : str
    edges : ndarray, shape (n_bins + 1,)
    mean, std : ndarray, shape (n_bins,)
        Mean and standard deviation of the residual in each bin (NaN in an empty bin).
    count : ndarray, shape (n_bins,)
    explained : float
        Fraction of the residual variance explained by the bin means (a correlation ratio η²):
        near 0 when the residual does not depend on the variable.
    """

    variable: str
    edges: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    count: np.ndarray
    explained: float


def binned_residual(variable: str, x: np.ndarray, residual: np.ndarray, n_bins: int = 24) -> BinnedResidual:
    """Bin ``residual`` against ``x`` in equal-count bins; η² says how much the bins explain."""
    x = np.asarray(x, dtype=float)
    r = np.asarray(residual, dtype=float)
    if x.shape != r.shape:
        raise ConfigError(f"binned_residual({variable}): shapes {x.shape} and {r.shape} differ")
    edges = np.unique(np.quantile(x, np.linspace(0, 1, n_bins + 1)))
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, edges.size - 2)
    nb = edges.size - 1
    count = np.bincount(idx, minlength=nb).astype(float)
    s1 = np.bincount(idx, r, minlength=nb)
    s2 = np.bincount(idx, r * r, minlength=nb)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = s1 / count
        std = np.sqrt(np.maximum(s2 / count - mean**2, 0.0))
    total = np.sum((r - r.mean()) ** 2)
    between = np.nansum(count * (mean - r.mean()) ** 2)
    return BinnedResidual(variable, edges, mean, std, count, float(between / total) if total > 0 else 0.0)


def residual_spectrum(residual: np.ndarray, dt: float, segment_s: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """Welch power spectral density of a residual: (frequency [Hz], PSD [unit²/Hz])."""
    r = np.asarray(residual, dtype=float)
    nper = int(min(r.size, max(16, round(segment_s / dt))))
    return sps.welch(r - r.mean(), fs=1.0 / dt, nperseg=nper)


def aux_correlation(residual: np.ndarray, aux: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Pearson correlation of the residual with every measured auxiliary input.

    A strong correlation (|ρ| well above the ≈ 1/√n_eff of independent signals) says that the
    input carries what the model lacks; a model that uses it must be reported as such.
    """
    r = np.asarray(residual, dtype=float)
    out = {}
    for name, a in aux.items():
        a = np.asarray(a, dtype=float)
        if a.shape != r.shape:
            raise ConfigError(f"aux_correlation: channel {name!r} has shape {a.shape}, residual {r.shape}")
        sa, sr = a.std(), r.std()
        out[name] = float(np.mean((a - a.mean()) * (r - r.mean())) / (sa * sr)) if sa > 0 and sr > 0 else 0.0
    return out


