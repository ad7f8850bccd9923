"""Elastic design spectra of NTC08 (Italian code, §3.2.3) and Eurocode 8 (EN 1998-1 §3.2.2).

Both codes use the same four-branch shape of the horizontal elastic acceleration
spectrum (NTC08 Eq 3.2.4, EC8 Eqs 3.2–3.5),

    0 ≤ T < T_B :  S_e = a_g S η F0 [T/T_B + (1 − T/T_B)/(η F0)]
    T_B ≤ T < T_C: S_e = a_g S η F0
    T_C ≤ T < T_D: S_e = a_g S η F0 T_C/T
    T_D ≤ T      : S_e = a_g S η F0 T_C T_D/T²

with the damping correction η = √(10/(5 + ξ)) ≥ 0.55, ξ in percent.  EC8 fixes F0 = 2.5 and
tabulates S, T_B, T_C, T_D per ground type; NTC08 gives F0 and T_C* per site and derives
S = S_S·S_T, T_C = C_C·T_C*, T_B = T_C/3 and T_D = 4 a_g/g + 1.6 s (Tables 3.2.V, 3.2.VI).

The displacement spectrum is S_De = S_e (T/2π)² up to T_E; between T_E and T_F it
tends linearly to the peak ground displacement d_g = 0.025 a_g S T_C T_D (NTC08 §3.2.3.2.3,
EC8 Annex A):

    T_E < T ≤ T_F: S_De = 0.025 a_g S T_C T_D [F0 η + (1 − F0 η)(T − T_E)/(T_F − T_E)]
    T > T_F      : S_De = d_g

The code demand on an isolation system of effective period T_is and equivalent damping
ζ is d = S_De(T_is, ζ) (thesis Eq 4.41).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hbis.errors import ModelError
from hbis.io.units import G

__all__ = [
    "ElasticSpectrum",
    "ntc08_spectrum",
    "eurocode8_spectrum",
    "damping_correction",
    "code_displacement_demand",
    "NTC08_SOIL",
    "NTC08_TOPOGRAPHY",
]

#: NTC08 Table 3.2.V: soil class -> (S_S lower bound, a, b, S_S upper bound, C_C factor,
#: C_C exponent), with S_S = clip(a − b·F0·a_g/g) and C_C = factor·(T_C*)^exponent.
NTC08_SOIL: dict[str, tuple[float, float, float, float, float, float]] = {
    "A": (1.00, 1.00, 0.00, 1.00, 1.00, 0.00),
    "B": (1.00, 1.40, 0.40, 1.20, 1.10, -0.20),
    "C": (1.00, 1.70, 0.60, 1.50, 1.05, -0.33),
    "D": (0.90, 2.40, 1.50, 1.80, 1.25, -0.50),
    "E": (1.00, 2.00, 1.10, 1.60, 1.15, -0.40),
}

#: NTC08 Table 3.2.VI: topographic category -> S_T (at the top of the relief).
NTC08_TOPOGRAPHY: dict[str, float] = {"T1": 1.0, "T2": 1.2, "T3": 1.2, "T4": 1.4}

#: NTC08 Table 3.2.VIII / EC8 Table A.1: ground type -> (T_E, T_F) (s).
_DISPLACEMENT_CORNERS: dict[str, tuple[float, float]] = {
    "A": (4.5, 10.0),
    "B": (5.0, 10.0),
    "C": (6.0, 10.0),
    "D": (6.0, 10.0),
    "E": (6.0, 10.0),
}

#: EC8 Tables 3.2 (type 1) and 3.3 (type 2): ground type -> (S, T_B, T_C, T_D) (s).
_EC8_TABLES: dict[int, dict[str, tuple[float, float, float, float]]] = {
    1: {
        "A": (1.00, 0.15, 0.40, 2.0),
        "B": (1.20, 0.15, 0.50, 2.0),
        "C": (1.15, 0.20, 0.60, 2.0),
        "D": (1.35, 0.20, 0.80, 2.0),
        "E": (1.40, 0.15, 0.50, 2.0),
    },
    2: {
        "A": (1.00, 0.05, 0.25, 1.2),
        "B": (1.35, 0.05, 0.25, 1.2),
        "C": (1.50, 0.10, 0.25, 1.2),
        "D": (1.80, 0.10, 0.30, 1.2),
        "E": (1.60, 0.05, 0.25, 1.2),
    },
}


@dataclass(frozen=True)
class ElasticSpectrum:
    """A code elastic spectrum, defined by its corner periods and amplification.

    Attributes
    ----------
    ag : float
        Design ground acceleration on rock a_g (m/s²).
    S : float
        Soil (and topography) factor.
    F0 : float
        Plateau amplification (2.5 in EC8).
    TB, TC, TD : float
        Corner periods (s) of the acceleration spectrum.
    TE, TF : float
        Corner periods (s) of the displacement spectrum.
    label : str
        Description (code, parameters), for reports.
    """

    ag: float
    S: float
    F0: float
    TB: float
    TC: float
    TD: float
    TE: float
    TF: float
    label: str = ""

    def __post_init__(self) -> None:
        for name in ("ag", "S", "F0", "TB", "TC", "TD", "TE", "TF"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ModelError(f"elastic spectrum: {name} must be > 0, got {value!r}")
        if not self.TB < self.TC < self.TD <= self.TE < self.TF:
            raise ModelError(
                "elastic spectrum: corner periods must satisfy TB < TC < TD <= TE < TF, got "
                f"TB={self.TB}, TC={self.TC}, TD={self.TD}, TE={self.TE}, TF={self.TF}"
            )

    def psa(self, periods, zeta: float = 0.05) -> np.ndarray:
        """Elastic pseudo-acceleration S_e(T) (m/s²) at damping ratio ``zeta`` (fraction).

        NTC08 Eq 3.2.4 / EC8 Eqs 3.2–3.5.
        """
        T = _periods(periods)
        eta = damping_correction(zeta)
        plateau = self.ag * self.S * eta * self.F0
        return np.select(
            [T < self.TB, T < self.TC, T < self.TD],
            [
                self.ag * self.S * (1.0 + (eta * self.F0 - 1.0) * T / self.TB),
                np.full_like(T, plateau),
                plateau * self.TC / np.maximum(T, self.TC),
            ],
            plateau * self.TC * self.TD / np.maximum(T, self.TD) ** 2,
        )

    def sd(self, periods, zeta: float = 0.05) -> np.ndarray:
        """Elastic displacement spectrum S_De(T) (m) at damping ratio ``zeta`` (fraction).

        S_e·(T/2π)² up to T_E, then linear to d_g = 0.025 a_g S T_C T_D at T_F, constant
        beyond (NTC08 §3.2.3.2.3, EC8 Annex A).
        """
        T = _periods(periods)
        eta = damping_correction(zeta)
        dg = 0.025 * self.ag * self.S * self.TC * self.TD
        ramp = dg * (self.F0 * eta + (1.0 - self.F0 * eta) * (T - self.TE) / (self.TF - self.TE))
        return np.select(
            [T <= self.TE, T <= self.TF],
            [self.psa(T, zeta) * (T / (2.0 * np.pi)) ** 2, ramp],
            dg,
        )


def damping_correction(zeta: float) -> float:
    """η = √(10/(5 + ξ)) ≥ 0.55, ξ = 100·ζ in percent (NTC08 Eq 3.2.6, EC8 Eq 3.6).

    Parameters
    ----------
    zeta : float
        Damping ratio as a fraction of critical (0.05 for 5 %).
    """
    if not (np.isfinite(zeta) and 0.0 <= zeta < 1.0):
        raise ModelError(f"damping ratio must be a fraction 0 <= zeta < 1, got {zeta!r}")
    return max(np.sqrt(10.0 / (5.0 + 100.0 * zeta)), 0.55)


def ntc08_spectrum(ag_g: float, F0: float, TC_star: float, soil: str = "A", topography="T1") -> ElasticSpectrum:
    """NTC08 horizontal elastic spectrum (§3.2.3.2.1) from the site parameters.

    Parameters
    ----------
    ag_g : float
        a_g on rock (g) for the limit state (e.g. 0.289 for the SLV of the thesis).
    F0 : float
        Maximum amplification of the spectrum (≥ 2.2 by the code's definition; not enforced).
    TC_star : float
        T_C* (s), start of the constant-velocity branch on rock.
    soil : str
        Ground class A–E (Table 3.2.II); gives S_S and C_C (Table 3.2.V).
    topography : str or float
        Category T1–T4 (Table 3.2.VI) or the value of S_T itself.

    Returns
    -------
    ElasticSpectrum
        S = S_S·S_T, T_C = C_C·T_C*, T_B = T_C/3, T_D = 4 a_g/g + 1.6 s.
    """
    _positive(ag_g=ag_g, F0=F0, TC_star=TC_star)
    if soil not in NTC08_SOIL:
        raise ModelError(f"NTC08: unknown soil class {soil!r}; known: {', '.join(NTC08_SOIL)}")
    lo, a, b, hi, cc_factor, cc_exponent = NTC08_SOIL[soil]
    S_S = min(max(a - b * F0 * ag_g, lo), hi)
    C_C = cc_factor * TC_star**cc_exponent
    S_T = _topography(topography)
    TC = C_C * TC_star
    TE, TF = _DISPLACEMENT_CORNERS[soil]
    label = f"NTC08 ag={ag_g:g} g, F0={F0:g}, TC*={TC_star:g} s, soil {soil}, S_T={S_T:g}"
    return ElasticSpectrum(ag_g * G, S_S * S_T, F0, TC / 3.0, TC, 4.0 * ag_g + 1.6, TE, TF, label)


def eurocode8_spectrum(ag_g: float, ground: str = "A", spectrum_type: int = 1) -> ElasticSpectrum:
    """EN 1998-1 horizontal elastic spectrum (§3.2.2.2, recommended Tables 3.2/3.3).

    Parameters
    ----------
    ag_g : float
        Design ground acceleration on type A ground a_g = γ_I a_gR (g).
    ground : str
        Ground type A–E.
    spectrum_type : int
        1 (M_s > 5.5) or 2.
    """
    _positive(ag_g=ag_g)
    if spectrum_type not in _EC8_TABLES:
        raise ModelError(f"EC8: spectrum type must be 1 or 2, got {spectrum_type!r}")
    if ground not in _EC8_TABLES[spectrum_type]:
        raise ModelError(f"EC8: unknown ground type {ground!r}; known: {', '.join(_EC8_TABLES[1])}")
    S, TB, TC, TD = _EC8_TABLES[spectrum_type][ground]
    TE, TF = _DISPLACEMENT_CORNERS[ground]
    label = f"EC8 type {spectrum_type} ag={ag_g:g} g, ground {ground}"
    return ElasticSpectrum(ag_g * G, S, 2.5, TB, TC, TD, TE, TF, label)


def code_displacement_demand(spectrum: ElasticSpectrum, T_is: float, zeta: float) -> float:
    """Displacement demand d(T_is, ζ) = S_De(T_is, ζ) on an isolation system (m), Eq 4.41.

    Parameters
    ----------
    spectrum : ElasticSpectrum
    T_is : float
        Effective period of the isolation system (s).
    zeta : float
        Its equivalent damping ratio (fraction, e.g. 0.187).
    """
    _positive(T_is=T_is)
    return float(spectrum.sd(T_is, zeta)[0])


def _periods(periods) -> np.ndarray:
    T = np.atleast_1d(np.asarray(periods, dtype=float))
    if not np.all(np.isfinite(T)) or np.any(T < 0.0):
        raise ModelError(f"periods must be finite and >= 0, got {periods!r}")
    return T


def _topography(topography) -> float:
    if isinstance(topography, str):
        if topography not in NTC08_TOPOGRAPHY:
            raise ModelError(
                f"NTC08: unknown topographic category {topography!r}; known: {', '.join(NTC08_TOPOGRAPHY)}"
            )
        return NTC08_TOPOGRAPHY[topography]
    value = float(topography)
    if not 1.0 <= value <= 1.4:
        raise ModelError(f"NTC08: topographic factor S_T must lie in [1.0, 1.4], got {value!r}")
    return value


def _positive(**values: float) -> None:
    for name, value in values.items():
        if not (np.isfinite(value) and value > 0.0):
            raise ModelError(f"{name} must be > 0, got {value!r}")
