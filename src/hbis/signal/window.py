"""Strong-motion window of a release test (thesis Sec 2.3).

The start t1 comes from the rate of change of the normalised cumulative squared
acceleration CSA_n (Eqs 2.7–2.9) with a threshold ε1 derived from the measured
noise, refined by a change-point (hinge) fit; the end t2 from the distance of the
raw integrated velocity to its post-event linear trend (Sec 2.3.2), with the trend
fitted right after the event where the record is quiet and the threshold ε_v
derived from the scatter about that line.  Every automatic choice can be
overridden; the values used are returned.  docs/signal.md gives the derivations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_trapezoid

from hbis.errors import RecordError

__all__ = [
    "StrongMotionWindow",
    "noise_sigma",
    "white_noise_sigma",
    "moving_mean",
    "csa_normalised",
    "csa_rate",
    "detect_onset",
    "detect_end",
]

#: Smoothing of dCSA_n/dt for the start (s) and the end (s) of the motion.
ONSET_SMOOTH_S = 0.010
END_SMOOTH_S = 0.100
#: Noise multiples of the automatic thresholds (see docs/signal.md).
K_ONSET = 3.0
K_QUIET = 1.5
K_VELOCITY = 3.0
#: A pre-event quiet run must last this long (s); a post-event one this long (s).
PRE_QUIET_S = 0.1
POST_QUIET_S = 1.0
#: Length of the post-event trend interval (s).
TREND_S = 2.0
#: The raw velocity must stay this long (s) in the band about its trend at t2.
IN_BAND_S = 0.2


@dataclass(frozen=True)
class StrongMotionWindow:
    """The window chosen for one signal, with the parameters that fixed it.

    Attributes
    ----------
    t1, t2 : float
        Start and end of strong motion (s, record time); td = t2 − t1.
    eps1 : float
        Threshold on dCSA_n/dt (1/s) that placed the coarse start (Eq 2.8a).
    eps_v : float
        Threshold on d_v = |v − v_lin| / max|v| that placed t2 (Sec 2.3.2).
    trend_interval : tuple[float, float]
        Record-time interval of the post-event linear velocity trend (s).
    sigma : float
        Robust noise standard deviation of the signal (its unit, e.g. m/s²).
    automatic : bool
        False if any of t1, t2, eps1, eps_v or the trend interval was given.
    """

    t1: float
    t2: float
    eps1: float
    eps_v: float
    trend_interval: tuple[float, float]
    sigma: float
    automatic: bool = True

    @property
    def td(self) -> float:
        """Duration of strong motion t2 − t1 (s)."""
        return self.t2 - self.t1


def noise_sigma(x) -> float:
    """Robust standard deviation 1.4826·median|x − median(x)| (MAD estimator)."""
    x = np.asarray(x, dtype=float)
    return float(1.4826 * np.median(np.abs(x - np.median(x))))


def white_noise_sigma(x) -> float:
    """Standard deviation of white noise on a sampled signal, from its first differences:
    the noise of a difference is √2 σ, and a smooth signal's own differences at the sampling
    rate are far below it (an upper bound otherwise); robust (:func:`noise_sigma`)."""
    return noise_sigma(np.diff(np.asarray(x, dtype=float))) / np.sqrt(2.0)


def moving_mean(x, n: int) -> np.ndarray:
    """Mean of ``x[j:j+n]`` for every j (length ``len(x) − n + 1``)."""
    c = np.concatenate([[0.0], np.cumsum(np.asarray(x, dtype=float))])
    return (c[n:] - c[:-n]) / n


def csa_normalised(acc, dt: float) -> np.ndarray:
    """Normalised cumulative squared acceleration CSA_n(t) (Eq 2.7), 0 → 1."""
    csa = cumulative_trapezoid(np.asarray(acc, dtype=float) ** 2, dx=dt, initial=0.0)
    if csa[-1] <= 0:
        raise RecordError("signal is identically zero: no strong motion")
    return csa / csa[-1]


def csa_rate(dev, dt: float, smooth_s: float = ONSET_SMOOTH_S) -> np.ndarray:
    """dCSA_n/dt (1/s) averaged over ``smooth_s``: mean of dev² over the window / CSA(t_max).

    Entry j covers samples j … j + w − 1 (w = smooth_s / dt); the result is
    shorter than ``dev`` by w − 1.
    """
    dev = np.asarray(dev, dtype=float)
    w = max(1, round(smooth_s / dt))
    return moving_mean(dev**2, w) / float(np.sum(dev**2) * dt)


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and (exclusive) end indices of the True runs of ``mask``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return edges[::2], edges[1::2]


def _onset_between_samples(y: np.ndarray) -> float:
    """Sub-sample position of the change point of ``y``: the least-squares hinge
    y ≈ c0 + J·[j ≥ k] + s·max(j − k, 0) over every k, at k − clip(J/s, 0, 1).

    A ramp that starts at a fraction φ of a sample before sample k reads s·(j − k) + s·φ at
    j ≥ k: the jump J = s·φ gives the fraction back. A step (breakaway friction letting go, a
    sudden release) starts within the sample interval before k, where the samples cannot tell
    where: a jump larger than a sample's ramp, |J| > |s|, places it at k − 1, the last sample at
    rest (docs/signal.md §3.1)."""
    j = np.arange(len(y), dtype=float)
    best, best_k, best_c = np.inf, 1, np.zeros(3)
    for k in range(1, len(y) - 2):
        X = np.column_stack([np.ones_like(j), (j >= k).astype(float), np.maximum(j - k, 0.0)])
        c, *_ = np.linalg.lstsq(X, y, rcond=None)
        sse = float(np.sum((X @ c - y) ** 2))
        if sse < best:
            best, best_k, best_c = sse, k, c
    jump, slope = float(best_c[1]), float(best_c[2])
    if abs(jump) > abs(slope):  # a step, whatever the ramp after it does
        return best_k - 1.0
    return best_k - max(jump / slope, 0.0) if slope else float(best_k)  # |J/s| <= 1 here


#: The onset's hinge reads this much of the motion after its first sample beyond 10σ (at least
#: two samples): the slope of the ramp, while the push still falls (the release ramp).
ONSET_RAMP_S = 0.005


def detect_onset(acc, dt: float, *, eps1: float | None = None) -> tuple[float, float, float]:
    """Start of strong motion: where, between two samples, the release motion begins.

    1. The event is located at the largest |a − median|.  σ is the MAD noise
       level of the samples before it.
    2. dCSA_n/dt, smoothed over ONSET_SMOOTH_S, is compared with
       ε1 = (K_ONSET·σ)² / CSA(t_max) (automatic) or the given ``eps1``; the
       coarse start is the end of the last run below ε1 lasting PRE_QUIET_S
       before the event (spikes earlier in the record are thus ignored).
    3. A hinge (quiet level, then a jump and a ramp) is fitted by least squares
       from 0.1 s before the coarse start to ONSET_RAMP_S after the first sample
       beyond 10σ; t1 lies between two samples, where its jump and slope place
       it (:func:`_onset_between_samples`).

    Parameters
    ----------
    acc : array_like
        Raw acceleration of the base (any unit).
    dt : float
        Time step (s).
    eps1 : float, optional
        Manual threshold on dCSA_n/dt (1/s).

    Returns
    -------
    i1 : float
        Position of t1 in samples (between two samples).
    eps1 : float
        Threshold used (1/s).
    sigma : float
        Noise level of ``acc``.
    """
    a = np.asarray(acc, dtype=float)
    dev = a - np.median(a)
    i_pk = int(np.argmax(np.abs(dev)))
    sigma = noise_sigma(a[:i_pk]) if i_pk >= 500 else noise_sigma(a)
    if sigma <= 0:
        raise RecordError("acceleration has no measurable noise level (constant samples)")
    dev = a - np.median(a[:i_pk]) if i_pk >= 500 else dev
    if abs(dev[i_pk]) < 10 * sigma:
        raise RecordError(
            f"no strong motion: the largest deviation {abs(dev[i_pk]):.3g} is below 10 times "
            f"the noise level {sigma:.3g}"
        )
    csa_max = float(np.sum(dev**2) * dt)
    w = max(1, round(ONSET_SMOOTH_S / dt))
    rate = csa_rate(dev, dt)
    eps = (K_ONSET * sigma) ** 2 / csa_max if eps1 is None else float(eps1)
    starts, ends = _runs(rate[: max(i_pk - w + 1, 0)] < eps)
    long = (ends - starts) * dt >= PRE_QUIET_S
    if not long.any():
        raise RecordError(
            f"no quiet stretch of {PRE_QUIET_S} s before the event peak at sample {i_pk}: "
            "cannot place the start of motion"
        )
    coarse = int(ends[long][-1]) + w - 1
    lo = max(0, coarse - round(0.1 / dt))
    beyond = np.flatnonzero(np.abs(dev[coarse:i_pk + 1]) > 10 * sigma)
    hi = coarse + (int(beyond[0]) if beyond.size else i_pk - coarse) + 1 + max(2, round(ONSET_RAMP_S / dt))
    hi = min(hi, a.size)
    if hi - lo < 5:
        return float(coarse), eps, sigma
    return lo + _onset_between_samples(a[lo:hi]), eps, sigma


def detect_end(
    acc,
    dt: float,
    i1: int,
    *,
    i_from: int | None = None,
    eps_v: float | None = None,
    trend_interval: tuple[int, int] | None = None,
) -> tuple[int, float, tuple[int, int], float]:
    """End of strong motion from the raw velocity and its post-event trend (Sec 2.3.2).

    1. The post-event level μ and noise σ are the median and MAD of the samples
       after the event peak.  The motion is quiet once the mean square of a − μ
       over END_SMOOTH_S stays below (K_QUIET·σ)² for POST_QUIET_S; the first such
       run after ``i_from`` starts the trend interval, of length TREND_S.
    2. v(t) = ∫ a from t1 (trapezoidal rule).  A straight line is fitted to v
       over the trend interval; s_r is the rms of its residual.
    3. Let t_c follow the last sample between ``i_from`` and the start of the
       trend interval where d(t) = |v − v_lin| exceeds K_VELOCITY·s_r
       (automatic) or ``eps_v``·max|v| (the thesis' rule).  t2 is the start of
       the first run from t_c on where d stays within the threshold for
       IN_BAND_S: normally t_c itself; later if a slow creep to rest, which the
       acceleration envelope cannot see, runs into the trend interval.
    4. Within that run, t2 moves on to the first sample where v − v_lin changes
       sign (if any): v(t2) then equals the trend's value, so the exact
       condition v(t2) = 0 of Eq 2.3e removes the robust baseline estimate, not
       the phase of a ringing below the noise.

    Parameters
    ----------
    acc : array_like
        Raw acceleration (any unit).
    dt : float
        Time step (s).
    i1 : int
        Index of t1.
    i_from : int, optional
        Earliest possible end (default i1).  Floors cannot stop before the base.
    eps_v : float, optional
        Manual threshold on the normalised distance d_v.
    trend_interval : (int, int), optional
        Manual trend interval (sample indices).

    Returns
    -------
    i2 : int
        Index of t2.
    eps_v : float
        Threshold used, normalised by max|v| as in the thesis.
    trend : (int, int)
        Trend interval used (sample indices).
    sigma : float
        Post-event noise level of ``acc``.
    """
    a = np.asarray(acc, dtype=float)
    n = len(a)
    i_from = i1 if i_from is None else int(i_from)
    v = cumulative_trapezoid(a[i1:] - np.median(a[max(0, i1 - 1000):i1 + 1]), dx=dt, initial=0.0)
    dev0 = a[i1:] - np.median(a[i1:])
    i_pk = i1 + int(np.argmax(np.abs(dev0)))
    post = a[i_pk:]
    sigma = noise_sigma(post)
    if trend_interval is None:
        w = max(1, round(END_SMOOTH_S / dt))
        ms = moving_mean((a - np.median(post)) ** 2, w)
        start = max(i_pk, i_from)
        starts, ends = _runs(ms[start:] < (K_QUIET * sigma) ** 2)
        long = (ends - starts) * dt >= POST_QUIET_S
        if not long.any():
            raise RecordError(
                f"the record never becomes quiet for {POST_QUIET_S} s after the event: "
                "cannot place the end of motion (give a trend interval)"
            )
        ia = start + int(starts[long][0])
        trend = (ia, min(n - 1, ia + round(TREND_S / dt)))
    else:
        trend = (int(trend_interval[0]), int(trend_interval[1]))
    ia, ib = trend
    if not (i1 < ia < ib < n) or ib - ia < 10:
        raise RecordError(f"trend interval samples {trend} are not inside the record after t1")
    tt = np.arange(ia, ib + 1) * dt
    coef = np.polyfit(tt, v[ia - i1:ib - i1 + 1], 1)
    s_r = float(np.std(v[ia - i1:ib - i1 + 1] - np.polyval(coef, tt)))
    j = np.arange(i_from, ib + 1)
    gap = v[j - i1] - np.polyval(coef, j * dt)
    vmax = float(np.max(np.abs(v[: ia - i1 + 1])))
    thr = K_VELOCITY * s_r if eps_v is None else float(eps_v) * vmax
    inband = np.abs(gap) <= thr
    over = np.flatnonzero(~inband[: ia - i_from])
    k = int(over[-1]) + 1 if over.size else 0
    starts, ends = _runs(inband[k:])
    long = ((ends - starts) * dt >= IN_BAND_S) | (k + ends == len(inband))
    i2 = int(j[k + starts[long][0]]) if long.any() else ia
    # Inside that run, move on to where v crosses its trend line: there the single
    # raw sample v(t2), which Eq 2.3e removes, equals the trend's robust value.
    g = gap[i2 - i_from:i2 - i_from + round(IN_BAND_S / dt) + 1]
    cross = np.flatnonzero(g * g[0] <= 0)
    i2 += int(cross[0]) if cross.size else 0
    return i2, thr / vmax, trend, sigma
