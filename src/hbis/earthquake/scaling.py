"""Amplitude scaling of a set of records to a code spectrum (NTC08 §3.2.3.6, thesis §4.8.1).

The rule of NTC08 used in the thesis: the *mean* 5 %-damped pseudo-acceleration spectrum
of the set must not fall more than 10 % below the elastic code spectrum at any period
of the range 0.15 s – 1.2·T_is (T_is the effective period of the isolation system),

    mean_i(s_i · PSA_i(T)) ≥ 0.9 · S_e(T)   for all T in [0.15 s, 1.2 T_is].

The rule constrains the mean only, so the factors s_i are not unique.  Two choices:

``"common"`` (default)
    one factor s for every record, the smallest that satisfies the rule,
    s = max_T 0.9 S_e(T) / mean_i PSA_i(T).  The relative intensities of the records
    are kept as recorded; the mean spectrum touches the 90 % bound at one period.
``"per-record"``
    each record is first normalised to the code spectrum over the range by its own
    factor r_i = exp(mean_T ln(S_e(T)/PSA_i(T))) (equal log-average spectral ratio), then
    the smallest common multiplier c that satisfies the rule is applied: s_i = c·r_i.
    This removes the intensity differences between records (as the PGA normalisation of
    REXEL does) at the price of stronger scaling of weak records.

The check is made on a grid of log-spaced periods over the range that also contains
the corner periods of the code spectrum falling inside it (where S_e has kinks); the grid
is then refined twice around the binding period (25 points between its neighbours each
time), so that the factor does not depend on where the grid happens to fall.  Between grid
points the mean spectrum may still dip slightly below the bound elsewhere in the range
(how much on the records of this project: docs/earthquake.md, Scaling).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from hbis.earthquake.code import ElasticSpectrum
from hbis.earthquake.spectra import response_spectrum
from hbis.errors import ModelError
from hbis.io.ground_motion import GroundMotionRecord

__all__ = ["ScalingResult", "scale_to_code", "scaling_periods", "RULES"]

#: The scaling rules implemented (see the module docstring).
RULES = ("common", "per-record")

#: Local refinement of the binding period: passes, and points added between the
#: neighbours of the binding grid period in each pass.
REFINE_PASSES = 2
REFINE_POINTS = 25


@dataclass(frozen=True)
class ScalingResult:
    """Scale factors of a record set and the check of the code rule.

    Attributes
    ----------
    factors : numpy.ndarray, shape (n_records,)
        Scale factor of each record.
    rule : str
        ``"common"`` or ``"per-record"``.
    periods : numpy.ndarray
        Check periods (s) covering [t_min, 1.2·T_is].
    record_psa : numpy.ndarray, shape (n_records, n_periods)
        Pseudo-acceleration of every *scaled* record (m/s²).
    mean_psa : numpy.ndarray
        Mean of ``record_psa`` (m/s²).
    code_psa : numpy.ndarray
        Code spectrum S_e at the check periods (m/s²).
    min_ratio : float
        min_T mean_psa/code_psa (≥ 1 − tolerance when the rule holds).
    critical_period : float
        Period (s) of that minimum.
    tolerance : float
        Allowed shortfall of the mean (0.10).
    """

    factors: np.ndarray
    rule: str
    periods: np.ndarray
    record_psa: np.ndarray
    mean_psa: np.ndarray
    code_psa: np.ndarray
    min_ratio: float
    critical_period: float
    tolerance: float


def scaling_periods(spectrum: ElasticSpectrum, T_is: float, t_min: float = 0.15, n: int = 300) -> np.ndarray:
    """Check periods: ``n`` log-spaced points over [t_min, 1.2·T_is] plus the code corners inside."""
    t_max = 1.2 * T_is
    if not (0.0 < t_min < t_max):
        raise ModelError(f"scaling range must satisfy 0 < t_min < 1.2*T_is, got t_min={t_min}, T_is={T_is}")
    corners = [T for T in (spectrum.TB, spectrum.TC, spectrum.TD) if t_min < T < t_max]
    return np.unique(np.concatenate([np.geomspace(t_min, t_max, n), corners]))


def scale_to_code(
    records: Sequence[GroundMotionRecord],
    spectrum: ElasticSpectrum,
    T_is: float,
    *,
    rule: str = "common",
    zeta: float = 0.05,
    tolerance: float = 0.10,
    t_min: float = 0.15,
    n_periods: int = 300,
) -> ScalingResult:
    """Scale factors that make the set's mean spectrum satisfy the NTC08 rule.

    Parameters
    ----------
    records : sequence of GroundMotionRecord
        The set (at least one record).
    spectrum : ElasticSpectrum
        Target code spectrum (5 %-damped ordinates are compared unless ``zeta`` says otherwise).
    T_is : float
        Effective period of the isolation system (s); the range ends at 1.2·T_is.
    rule : {"common", "per-record"}
        How the factors are chosen (module docstring).
    zeta : float
        Damping ratio of the spectra compared (fraction).
    tolerance : float
        Allowed shortfall of the mean below the code spectrum (0.10 = 10 %).
    t_min : float
        Start of the range (s).
    n_periods : int
        Number of log-spaced check periods.

    Returns
    -------
    ScalingResult
    """
    if not records:
        raise ModelError("scale_to_code: the record set is empty")
    if rule not in RULES:
        raise ModelError(f"scale_to_code: unknown rule {rule!r}; known: {', '.join(RULES)}")
    if not 0.0 <= tolerance < 1.0:
        raise ModelError(f"scale_to_code: tolerance must lie in [0, 1), got {tolerance!r}")
    periods = scaling_periods(spectrum, T_is, t_min, n_periods)
    psa = _psa(records, periods, zeta)
    if rule == "common":
        base = np.ones(len(records))
    else:
        base = np.exp(np.mean(np.log(spectrum.psa(periods, zeta) / psa), axis=1))
    for _ in range(REFINE_PASSES):
        need = (1.0 - tolerance) * spectrum.psa(periods, zeta) / np.mean(base[:, None] * psa, axis=0)
        k = int(np.argmax(need))
        lo, hi = periods[max(k - 1, 0)], periods[min(k + 1, periods.size - 1)]
        extra = np.setdiff1d(np.linspace(lo, hi, REFINE_POINTS), periods)
        periods = np.concatenate([periods, extra])
        psa = np.concatenate([psa, _psa(records, extra, zeta)], axis=1)
        order = np.argsort(periods)
        periods, psa = periods[order], psa[:, order]
    code = spectrum.psa(periods, zeta)
    multiplier = float(np.max((1.0 - tolerance) * code / np.mean(base[:, None] * psa, axis=0)))
    factors = multiplier * base
    scaled = factors[:, None] * psa
    mean = scaled.mean(axis=0)
    ratio = mean / code
    k = int(np.argmin(ratio))
    return ScalingResult(factors, rule, periods, scaled, mean, code, float(ratio[k]), float(periods[k]), tolerance)


def _psa(records: Sequence[GroundMotionRecord], periods: np.ndarray, zeta: float) -> np.ndarray:
    """Pseudo-acceleration spectra, one row per record (m/s²)."""
    return np.array([response_spectrum(r.acc, r.dt, periods, zeta).psa for r in records])
