"""Stage 1: the isolation system on a rigid superstructure (Sec 3.4, Eqs 3.3, 3.6).

Model (Eq 3.3): one DOF, the whole building as a rigid block of mass m on ``n_bearings``
bilinear rubber bearings (k0, k1, Q per bearing), Coulomb sliders of total force μN and a
linear viscous damper ``c = 2ζ√(n_bearings·k0·m)`` (ζ refers to the elastic-branch stiffness of
all bearings, the stiffness of the first phase of the free vibration):

    m ü_b + c u̇_b + n F_e(u_b; k0, k1, Q) + μN sign(u̇_b) = p(t).

What the data fix
-----------------
Free vibration cannot fix m: multiplying m, k0, k1, Q, μN and c by one factor leaves the
response unchanged (tested to round-off). The search therefore runs on the **ratios**

    S = [k0/m, k1/m, Q/m, μN/m, ζ]      (1/s², 1/s², m/s², m/s², -)

and the scale comes from outside: the load-cell push force at release (``push_force_kN``),
which balances the rubber force at u0 on its loading branch plus the friction,

    P0 = n F_e(u0) + μN   ⇒   m = P0 / (n F_e(u0)/m + μN/m),

or a mass given by the user. With neither, the ratios are reported and m is not identified.

Time origin
-----------
The processed records start at t1, the onset of base motion (docs/signal.md): the push load
starts to drop Δt = 2μN/P0 · t_r earlier (the sliders unload and reverse while the base
sticks). The model is simulated from the start of the release ramp (engine
:class:`~hbis.engine.Release`, push-phase friction, load P0) and sampled at Δt + k·dt, i.e.
the same motion that starts at t1; Δt (:meth:`~hbis.engine.Release.slip_delay`) is a function
of the candidate's own ratios.

Simulator
---------
:func:`isolation_response` is the only place that runs the model. The rigid model is solved
exactly (:func:`hbis.engine.exact_sdof.release_response`: closed form between located events,
sampled on the records' axis), so the fit carries no time-step error; the flexible model runs
through the engine's release-test simulation (:func:`hbis.engine.batch.simulate_release`), a
whole population per compiled call, in parallel over candidates.

Flexible variant
----------------
Given the superstructure per unit building mass (floor-mass fractions, K_ss/m, C_ss/m, e.g. from
declared modal data), the same ratios parameterise the (1 + N)-DOF model, whose floors are
compared each with its own record in Eq 3.6; this removes the rigid model's own bias.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time as _time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hbis.engine import Release
from hbis.engine.batch import simulate_release
from hbis.engine.exact_sdof import release_distance, release_response
from hbis.errors import ConfigError, ModelError
from hbis.identify.cmaes import IdentificationResult, ParameterSpace, minimize
from hbis.identify.fitness import channel_centre, isolation_fitness, nrmse
from hbis.identify.stats import (
    IsolationProperties,
    Repeatability,
    isolation_properties,
    local_sensitivity,
    repeatability,
)
from hbis.model import BilinearBearing, Building, CoulombSliders, Superstructure, ViscousDamper

__all__ = [
    "PHYSICAL_NAMES",
    "RATIO_NAMES",
    "THESIS_TABLE_3_3",
    "DEFAULT_SEARCH",
    "isolation_building",
    "isolation_response",
    "mass_from_push",
    "per_unit_mass",
    "ratio_space",
    "IsolationFitness",
    "IsolationParameters",
    "IsolationIdentification",
    "identify_isolation",
    "fitness_profile",
]

#: Physical stage-1 parameters (Table 3.3): m [t], k0, k1 [kN/m per bearing], Q [kN per
#: bearing], mu [-], zeta [-].
PHYSICAL_NAMES = ("m", "k0", "k1", "Q", "mu", "zeta")
PHYSICAL_UNITS = ("t", "kN/m", "kN/m", "kN", "", "")
#: Searched (scale-free) parameters.
RATIO_NAMES = ("k0/m", "k1/m", "Q/m", "muN/m", "zeta")
RATIO_UNITS = ("1/s2", "1/s2", "m/s2", "m/s2", "")
#: Which physical parameter a ratio bound stands for.
_RATIO_OF = dict(zip(RATIO_NAMES, ("k0", "k1", "Q", "mu", "zeta")))

#: Table 3.3: start point and bounds of the thesis (mu, zeta as ratios; the text gives
#: mu ∈ [0, 4] %, the table [0, 5] %).
THESIS_TABLE_3_3: dict[str, dict[str, float]] = {
    "x0": {"m": 2000, "k0": 5806, "k1": 825, "Q": 38.5, "mu": 0.005, "zeta": 0.01},
    "lower": {"m": 1500, "k0": 2000, "k1": 600, "Q": 25, "mu": 0.0, "zeta": 0.0},
    "upper": {"m": 2400, "k0": 7000, "k1": 1000, "Q": 50, "mu": 0.05, "zeta": 0.05},
}

#: Default search: Table 3.3's start, its bounds widened where the thesis' optima sat on
#: them (m = 2400 t and k1 = 600 kN/m for tests 10, 09, 06; k0 near 2000 kN/m).
DEFAULT_SEARCH: dict[str, dict[str, float]] = {
    "x0": dict(THESIS_TABLE_3_3["x0"]),
    "lower": {"m": 1500, "k0": 1500, "k1": 400, "Q": 20, "mu": 0.0, "zeta": 0.0},
    "upper": {"m": 3000, "k0": 7000, "k1": 1000, "Q": 60, "mu": 0.05, "zeta": 0.05},
}

#: Candidates simulated at a time (bounds the memory of the histories of a large population).
_CHUNK = 128

#: Fitness of a non-physical candidate (k1 >= k0); Eq 3.6 of a motionless model is 2 per floor.
_WALL = 1e3


def _check_physical(name: str, mapping: Mapping[str, float]) -> dict[str, float]:
    unknown = sorted(set(mapping) - set(PHYSICAL_NAMES))
    if unknown:
        raise ConfigError(f"stage 1 {name}: unknown parameter(s) {unknown}; known: {list(PHYSICAL_NAMES)}")
    out = {}
    for k, v in mapping.items():
        try:
            out[k] = float(v)
        except (TypeError, ValueError):
            raise ConfigError(f"stage 1 {name}: {k} = {v!r} is not a number") from None
        if not math.isfinite(out[k]):
            raise ConfigError(f"stage 1 {name}: {k} = {v!r} is not finite")
    return out


def isolation_building(m: float, k0: float, k1: float, Q: float, muN: float, zeta: float,
                       n_bearings: int = 16, superstructure: Superstructure | None = None) -> Building:
    """The stage-1 model as an engine :class:`~hbis.model.Building`.

    Parameters
    ----------
    m : float
        Mass of the whole building [t].
    k0, k1 : float
        Stiffnesses of one bearing [kN/m].
    Q : float
        Characteristic strength of one bearing [kN].
    muN : float
        Total sliding force of the sliders [kN].
    zeta : float
        Viscous damping ratio on the elastic stiffness: ``c = 2ζ√(n_bearings·k0·m)`` [kN·s/m].
    n_bearings : int
    superstructure : Superstructure, optional
        ``None``: the rigid one-DOF model of Eq 3.3. Otherwise the floors **per unit building
        mass** (masses as fractions of m, K_ss and C_ss per tonne of building; see
        :func:`per_unit_mass`): the flexible (1 + N)-DOF model with base mass m(1 − Σ fractions).
    """
    c = 2 * zeta * math.sqrt(n_bearings * k0 * m)
    floors, base = None, m
    if superstructure is not None:
        floors = superstructure.scaled(m)
        base = m - float(floors.masses.sum())
    return Building(
        base, floors,
        bearings=(BilinearBearing(k0, k1, Q, count=n_bearings),),
        sliders=(CoulombSliders(muN, 1.0),),
        dampers=(ViscousDamper(c),) if c > 0 else (),
    )


def per_unit_mass(superstructure: Superstructure, building_mass_t: float) -> Superstructure:
    """A superstructure of a building of mass ``building_mass_t`` expressed per tonne of building.

    Raises
    ------
    ConfigError
        The floors weigh as much as the building or more.
    """
    if not (math.isfinite(building_mass_t) and building_mass_t > float(superstructure.masses.sum())):
        raise ConfigError(f"stage 1: building mass {building_mass_t} t must exceed the floor masses "
                          f"({float(superstructure.masses.sum()):.1f} t)")
    return superstructure.scaled(1.0 / building_mass_t)


def isolation_response(X: np.ndarray, u0: float, ramp_s: float, dt: float, n_samples: int,
                       n_bearings: int = 16, superstructure: Superstructure | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Displacement and velocity of the stage-1 model for a batch of ratio vectors.

    Parameters
    ----------
    X : ndarray, shape (n_candidates, 5)
        Rows ``[k0/m, k1/m, Q/m, μN/m, ζ]`` (:data:`RATIO_NAMES`), with k0 > k1 > 0.
    u0 : float
        Push displacement at release [m].
    ramp_s : float
        Duration of the linear release of the push load [s].
    dt : float
        Sampling interval of the output (and time step of the simulation) [s].
    n_samples : int
        Output samples; sample k is at time k·dt after the slip onset (see the module notes).
    superstructure : Superstructure, optional
        Floors per unit building mass (flexible model); None for the rigid model.

    Returns
    -------
    u, v : ndarray, shape (n_candidates, n_dof, n_samples)
        Displacement [m] and velocity [m/s] relative to the ground of every DOF (the base only
        for the rigid model).
    """
    X = np.atleast_2d(np.asarray(X, dtype=float))
    if superstructure is None:
        u, v, _ = release_response(X, u0, ramp_s, dt, n_samples, n_bearings)
        return u[:, None], v[:, None]
    buildings = [isolation_building(1.0, k0, k1, Q, muN, zeta, n_bearings, superstructure)
                 for k0, k1, Q, muN, zeta in X]
    res = simulate_release(buildings, Release(u0, ramp_s), dt, n_samples)
    if not np.all(res.ok):
        bad = int(np.flatnonzero(~res.ok)[0])
        raise ModelError(f"stage 1: candidate {X[bad].tolist()} has a singular MLF matrix D")
    return res.u, res.v


def ratio_space(x0: Mapping[str, float], lower: Mapping[str, float], upper: Mapping[str, float],
                *, N: float = 13_900.0, mass_t: float | None = None, sigma0: float = 0.25) -> ParameterSpace:
    """The searched ratio space from physical start point and bounds (names :data:`PHYSICAL_NAMES`).

    ``k/m`` ranges over ``[k_lo/m_hi, k_hi/m_lo]`` (with a given ``mass_t``, m_lo = m_hi = mass_t)
    and its start is ``k_0/m_0``; ``μN/m`` likewise; ζ as given. Missing keys of ``x0``, ``lower``,
    ``upper`` are taken from :data:`DEFAULT_SEARCH`.

    Raises
    ------
    ConfigError
        Unknown names, non-numbers, lower ≥ upper, start outside bounds (named in physical
        terms), a non-positive mass bound.
    """
    p = {key: {**DEFAULT_SEARCH[key], **_check_physical(key, given)}
         for key, given in (("x0", x0), ("lower", lower), ("upper", upper))}
    for name in PHYSICAL_NAMES:
        lo, hi, x = p["lower"][name], p["upper"][name], p["x0"][name]
        if not lo < hi:
            raise ConfigError(f"stage 1: parameter {name!r}: lower bound {lo} is not below upper bound {hi}")
        if not lo <= x <= hi:
            raise ConfigError(f"stage 1: parameter {name!r}: start point {x} is outside its bounds [{lo}, {hi}]")
    if mass_t is not None:
        if not (math.isfinite(mass_t) and mass_t > 0):
            raise ConfigError(f"stage 1: given mass {mass_t!r} t must be finite and > 0")
        m0 = m_lo = m_hi = float(mass_t)
    else:
        m0, m_lo, m_hi = p["x0"]["m"], p["lower"]["m"], p["upper"]["m"]
    if not m_lo > 0:
        raise ConfigError(f"stage 1: the lower mass bound {m_lo} t must be > 0")
    for name in ("k0", "k1", "Q"):
        if not p["lower"][name] > 0:
            raise ConfigError(f"stage 1: the lower bound of {name} ({p['lower'][name]}) must be > 0")
    if p["lower"]["mu"] < 0 or p["lower"]["zeta"] < 0:
        raise ConfigError("stage 1: the lower bounds of mu and zeta must be >= 0")
    scale = {"k0": 1.0, "k1": 1.0, "Q": 1.0, "mu": N}
    x_r, lo_r, hi_r = [], [], []
    for name in ("k0", "k1", "Q", "mu"):
        s = scale[name]
        x_r.append(s * p["x0"][name] / m0)
        lo_r.append(s * p["lower"][name] / m_hi)
        hi_r.append(s * p["upper"][name] / m_lo)
    x_r.append(p["x0"]["zeta"])
    lo_r.append(p["lower"]["zeta"])
    hi_r.append(p["upper"]["zeta"])
    return ParameterSpace(RATIO_NAMES, tuple(x_r), tuple(lo_r), tuple(hi_r), sigma0=sigma0, units=RATIO_UNITS)


@dataclass(frozen=True)
class IsolationFitness:
    """Batched Eq 3.6 of the rigid model on ratio vectors, for :func:`~hbis.identify.cmaes.minimize`.

    Parameters
    ----------
    disp, vel : ndarray, shape (n_levels, n_samples)
        Measured absolute displacements [m] and velocities [m/s] of every level (base and
        floors), from the slip onset t1 on (``ProcessedTest.disp``, ``.vel``).
    dt : float
        Sampling interval [s].
    u0 : float
        Push displacement [m].
    ramp_s : float
        Duration of the release ramp [s].
    n_bearings : int
    superstructure : Superstructure, optional
        Floors per unit building mass for the flexible model (:func:`per_unit_mass`); each floor
        record is then compared with its own model floor.

    Candidates with k1 ≥ k0 are not simulated; they get a wall value above any simulated
    fitness.
    """

    disp: np.ndarray
    vel: np.ndarray
    dt: float
    u0: float
    ramp_s: float = 0.02
    n_bearings: int = 16
    superstructure: Superstructure | None = None

    def __post_init__(self) -> None:
        u = np.asarray(self.disp, dtype=float)
        v = np.asarray(self.vel, dtype=float)
        if u.ndim != 2 or u.shape != v.shape or u.shape[1] < 2:
            raise ConfigError(
                f"stage 1: displacements {u.shape} and velocities {v.shape} must both be (n_levels, n_samples)"
            )
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(v))):
            raise ConfigError("stage 1: the measured displacements or velocities contain non-finite samples")
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ConfigError(f"stage 1: time step dt = {self.dt} s must be finite and > 0")
        if not (math.isfinite(self.u0) and self.u0 != 0):
            raise ConfigError(f"stage 1: push displacement u0 = {self.u0} m must be finite and non-zero")
        if not (math.isfinite(self.ramp_s) and self.ramp_s >= 0):
            raise ConfigError(f"stage 1: release ramp {self.ramp_s} s must be >= 0")
        ss = self.superstructure
        if ss is not None:
            if ss.n_floors + 1 != u.shape[0]:
                raise ConfigError(f"stage 1: the superstructure has {ss.n_floors} floors, the records "
                                  f"{u.shape[0] - 1} levels above the base")
            if not float(ss.masses.sum()) < 1:
                raise ConfigError("stage 1: the superstructure must be given per unit building mass "
                                  f"(floor-mass fractions summing below 1, got {float(ss.masses.sum()):.4g})")
        object.__setattr__(self, "disp", u)
        object.__setattr__(self, "vel", v)

    @functools.cached_property
    def _centres(self):
        """Channel centres of the records (rigid model: Eq 3.6 of one history against every
        floor, :class:`~hbis.identify.fitness.ChannelCentre`), computed once per fitness."""
        return channel_centre(self.disp), channel_centre(self.vel)

    def response(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u, v) of the model, shape (n_candidates, n_dof, n_samples) (n_dof = 1 when rigid)."""
        return isolation_response(X, self.u0, self.ramp_s, self.dt, self.disp.shape[1], self.n_bearings,
                                  self.superstructure)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        ok = np.flatnonzero(X[:, 0] > X[:, 1])
        f = _WALL * (1.0 + X[:, 1] / X[:, 0])
        if self.superstructure is None and ok.size:
            # Eq 3.6 of one history against every floor (fitness.ChannelCentre), the squared
            # distances reduced inside the exact solver: no histories of the population in memory
            cu, cv = self._centres
            d = release_distance(X[ok], self.u0, self.ramp_s, self.dt, cu.mean, cv.mean, self.n_bearings)
            f[ok] = cu.weight * d[:, 0] + cu.spread + cv.weight * d[:, 1] + cv.spread
            return f
        for rows in np.array_split(ok, -(-ok.size // _CHUNK)) if ok.size else ():
            u, v = self.response(X[rows])
            f[rows] = isolation_fitness(self.disp, self.vel, u, v)
        return f


@dataclass(frozen=True)
class IsolationParameters:
    """Stage-1 parameters: the identified ratios and, when the scale is known, physical values.

    Attributes
    ----------
    k0_m, k1_m : float
        k0/m, k1/m per bearing [1/s²].
    Q_m : float
        Q/m per bearing [m/s²].
    muN_m : float
        Total friction force over mass [m/s²].
    zeta : float
        Viscous damping ratio (on n·k0).
    m : float or None
        Mass [t]; None when not identifiable (no push force, no given mass).
    N : float
        Slider axial load [kN] that turns μN into μ.
    """

    k0_m: float
    k1_m: float
    Q_m: float
    muN_m: float
    zeta: float
    m: float | None
    N: float = 13_900.0

    @property
    def ratios(self) -> tuple[float, ...]:
        return (self.k0_m, self.k1_m, self.Q_m, self.muN_m, self.zeta)

    def physical(self) -> dict[str, float] | None:
        """``{m, k0, k1, Q, mu, zeta}`` (t, kN/m, kN/m, kN, -, -), or None without a scale."""
        if self.m is None:
            return None
        m = self.m
        return {"m": m, "k0": self.k0_m * m, "k1": self.k1_m * m, "Q": self.Q_m * m,
                "mu": self.muN_m * m / self.N, "zeta": self.zeta}


def mass_from_push(ratios, u0: float, ramp_s: float, n_bearings: int, push_force_kN: float | None,
                   mass_t: float | None = None) -> float | None:
    """Building mass [t] of stage-1 ratios: ``mass_t`` when given, else the mass whose model
    push force at release equals the load-cell reading (:meth:`hbis.engine.Release.mass_scale`
    of the model per unit mass), else None (not identifiable)."""
    if mass_t is not None:
        return float(mass_t)
    if push_force_kN is None:
        return None
    unit = isolation_building(1.0, *(float(r) for r in ratios[:5]), n_bearings)
    return Release(u0, ramp_s).mass_scale(unit, push_force_kN)


@dataclass(frozen=True)
class IsolationIdentification:
    """Result of :func:`identify_isolation`.

    Attributes
    ----------
    identification : IdentificationResult
        The CMA-ES runs in ratio space (:data:`RATIO_NAMES`).
    parameters : IsolationParameters
        The best run's parameters.
    mass_source : str or None
        ``"push_force"``, ``"given"`` or None (m not identifiable).
    run_parameters : tuple of IsolationParameters
        Every run's solution, in IPOP order.
    repeat : Repeatability
        Judged on the physical parameters (m, k0, k1, Q, μ, ζ) when the scale is known, else on
        the ratios, and on the fitness.
    on_bound : dict
        ``{physical name: "lower"|"upper"}`` of the parameters whose ratio ended on a bound of
        the search, plus ``"m"`` if the recovered mass lies outside the given mass bounds.
    nrmse_disp, nrmse_vel : tuple of float
        NRMSE [%] of the best model per level against the measured displacement and velocity.
    derived : IsolationProperties or None
        Table 3.4 quantities at D = u0 (None without a scale).
    weak_directions : tuple of str
        Combinations of the interior ratios along which the fitness curvature is below 1e-3 of
        the largest (:meth:`~hbis.identify.stats.LocalSensitivity.weak_directions`).
    bound_sensitivity : dict
        For each parameter on a bound, the relative rise of the fitness when it moves 1 % of its
        range into the box: how firmly the data hold it there (ζ = 0 is typically weak).
    wall_s : float
        Wall time of the search [s].
    model : str
        ``"rigid"`` (Eq 3.3) or ``"flexible"`` (given superstructure).
    superstructure : Superstructure or None
        The floors per unit building mass of the flexible model.
    """

    identification: IdentificationResult
    parameters: IsolationParameters
    mass_source: str | None
    run_parameters: tuple[IsolationParameters, ...]
    repeat: Repeatability
    on_bound: dict[str, str]
    nrmse_disp: tuple[float, ...]
    nrmse_vel: tuple[float, ...]
    derived: IsolationProperties | None
    weak_directions: tuple[str, ...]
    bound_sensitivity: dict[str, float]
    wall_s: float
    model: str = "rigid"
    superstructure: Superstructure | None = None

    @property
    def evaluations_per_s(self) -> float:
        """Fitness evaluations per second of wall time."""
        return self.identification.evaluations / self.wall_s if self.wall_s > 0 else float("nan")

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary: ``parameters`` (m [t] or None, k0, k1 [kN/m per bearing], Q [kN per
        bearing], mu [%], zeta [%]), the ``ratios``, ``error``, ``repeat`` "k/n" (on the
        parameters and the fitness), ``runs`` (every run's parameters and fitness), ``derived``
        (Table 3.4), bound hits, weak directions, NRMSE, evaluations and their rate."""
        def physical(p: IsolationParameters) -> dict[str, float | None]:
            ph = p.physical()
            if ph is None:
                return {"m": None, "k0": None, "k1": None, "Q": None, "mu": None, "zeta": 100 * p.zeta}
            return {**ph, "mu": 100 * ph["mu"], "zeta": 100 * ph["zeta"]}

        ident = self.identification
        derived = None
        if self.derived is not None:
            derived = dataclasses.asdict(self.derived)
            for key in ("zeta_rubber", "zeta_sliders", "zeta_eq"):
                derived[key] *= 100
        return {
            "parameters": physical(self.parameters),
            "units": {"m": "t", "k0": "kN/m per bearing", "k1": "kN/m per bearing", "Q": "kN per bearing",
                      "mu": "%", "zeta": "% (c = 2 zeta sqrt(n k0 m))"},
            "model": self.model,
            "mass_source": self.mass_source,
            "mass_identifiable": self.mass_source is not None,
            "ratios": dict(zip(RATIO_NAMES, self.parameters.ratios)),
            "error": ident.best_f,
            "repeat": str(self.repeat),
            "repeat_parameters": f"{self.repeat.k_x}/{self.repeat.n}",
            "repeat_fitness": f"{self.repeat.k_f}/{self.repeat.n}",
            "on_bound": self.on_bound,
            "weak_directions": list(self.weak_directions),
            "bound_sensitivity": self.bound_sensitivity,
            "nrmse_disp": list(self.nrmse_disp),
            "nrmse_vel": list(self.nrmse_vel),
            "derived": derived,
            "derived_units": {"D_y": "m", "k_eff": "kN/m per bearing", "T_0": "s", "T_eff": "s", "T_1": "s",
                              "f_0": "Hz", "f_eff": "Hz", "f_1": "Hz", "W_D_rubber": "kN m",
                              "W_D_sliders": "kN m", "zeta_rubber": "%", "zeta_sliders": "%", "zeta_eq": "%"},
            "evaluations": ident.evaluations,
            "wall_s": self.wall_s,
            "evaluations_per_s": self.evaluations_per_s,
            "runs": [{"parameters": physical(p), "ratios": dict(zip(RATIO_NAMES, p.ratios)), "error": r.f,
                      "evaluations": r.evaluations, "iterations": r.iterations, "stop": list(r.stop),
                      "popsize": r.popsize, "seed": r.seed}
                     for p, r in zip(self.run_parameters, ident.runs)],
        }


def identify_isolation(
    disp: np.ndarray,
    vel: np.ndarray,
    dt: float,
    u0: float,
    *,
    push_force_kN: float | None = None,
    mass_t: float | None = None,
    x0: Mapping[str, float] | None = None,
    lower: Mapping[str, float] | None = None,
    upper: Mapping[str, float] | None = None,
    sigma0: float = 0.25,
    ramp_s: float = 0.02,
    N: float = 13_900.0,
    n_bearings: int = 16,
    runs: int = 10,
    seed: int = 1,
    popsize: int | None = None,
    options: Mapping[str, Any] | None = None,
    scheduler: Any = "local",
    checkpoint: Any = None,
    progress: bool | None = None,
    tol_x: float = 0.005,
    tol_f: float = 0.01,
    superstructure: Superstructure | None = None,
) -> IsolationIdentification:
    """Identify the isolation system from the absolute response of all levels (Sec 3.4).

    Parameters
    ----------
    disp, vel : ndarray, shape (n_levels, n_samples)
        Adjusted absolute displacements [m] and velocities [m/s] of every level from t1 on
        (``ProcessedTest.disp``, ``.vel``).
    dt : float
        Sampling interval [s].
    u0 : float
        Push displacement at release [m] (sidecar ``u0_m``).
    push_force_kN : float, optional
        Load-cell push force at release [kN]; fixes m (see the module notes).
    mass_t : float, optional
        A known mass [t]; takes precedence over ``push_force_kN`` and narrows the ratio bounds.
    x0, lower, upper : mapping, optional
        Physical start point and bounds by :data:`PHYSICAL_NAMES` (missing entries from
        :data:`DEFAULT_SEARCH`; mu and zeta as ratios).
    sigma0 : float
        Initial step as a fraction of each ratio's range.
    ramp_s : float
        Duration of the linear release of the push load [s] (0.02 s as in the engine's default).
    N : float
        Axial load on the sliders [kN] (13,900 kN for Augusta).
    n_bearings : int
        Number of rubber bearings (16 for Augusta).
    runs, seed, popsize, options, scheduler, checkpoint, progress, tol_x, tol_f
        Passed to :func:`hbis.identify.cmaes.minimize`.
    superstructure : Superstructure, optional
        Floors per unit building mass (:func:`per_unit_mass`): fit the flexible (1 + N)-DOF model
        instead of the rigid one (each floor against its own record).

    Returns
    -------
    IsolationIdentification
    """
    if push_force_kN is not None and not (math.isfinite(push_force_kN) and push_force_kN != 0):
        raise ConfigError(f"stage 1: push force {push_force_kN!r} kN must be finite and non-zero")
    space = ratio_space(x0 or {}, lower or {}, upper or {}, N=N, mass_t=mass_t, sigma0=sigma0)
    fitness = IsolationFitness(disp, vel, float(dt), float(u0), float(ramp_s), int(n_bearings), superstructure)
    start = _time.perf_counter()
    result = minimize(fitness, space, runs=runs, seed=seed, popsize=popsize, options=options,
                      scheduler=scheduler, checkpoint=checkpoint, progress=progress, tol_x=tol_x, tol_f=tol_f)
    wall = _time.perf_counter() - start
    source = "given" if mass_t is not None else "push_force" if push_force_kN is not None else None

    def params(x) -> IsolationParameters:
        x = np.asarray(x, dtype=float)
        return IsolationParameters(*x.tolist(), m=mass_from_push(x, u0, ramp_s, n_bearings, push_force_kN, mass_t), N=N)

    runs_p = tuple(params(r.x) for r in result.runs)
    best = params(result.best_x)
    fs = np.array([r.f for r in result.runs])
    if source is None:
        xs, scale = np.array([p.ratios for p in runs_p]), space.span
    else:
        xs = np.array([[p.physical()[k] for k in PHYSICAL_NAMES] for p in runs_p])
        full = {key: {**DEFAULT_SEARCH[key], **_check_physical(key, given or {})}
                for key, given in (("lower", lower), ("upper", upper))}
        scale = np.array([full["upper"][k] - full["lower"][k] for k in PHYSICAL_NAMES])
        scale[0] = max(scale[0], 1e-3 * best.m)
    rep = repeatability(xs, fs, scale, tol_x=tol_x, tol_f=tol_f)
    hits = {_RATIO_OF[n]: side for n, side in result.bound_hits.items()}
    if source == "push_force":
        m_lo = {**DEFAULT_SEARCH["lower"], **_check_physical("lower", lower or {})}["m"]
        m_hi = {**DEFAULT_SEARCH["upper"], **_check_physical("upper", upper or {})}["m"]
        if not m_lo <= best.m <= m_hi:
            hits["m"] = "lower" if best.m < m_lo else "upper"
    u, v = fitness.response(np.asarray(result.best_x)[None])
    weak = _weak_directions(fitness, space, np.asarray(result.best_x))
    derived = None
    if best.m is not None:
        ph = best.physical()
        derived = isolation_properties(m=ph["m"], k0=ph["k0"], k1=ph["k1"], Q=ph["Q"], mu=ph["mu"],
                                       D=abs(u0), N=N, n_bearings=n_bearings)
    return IsolationIdentification(
        identification=result,
        parameters=best,
        mass_source=source,
        run_parameters=runs_p,
        repeat=rep,
        on_bound=hits,
        nrmse_disp=tuple(nrmse(fitness.disp, u[0]).tolist()),
        nrmse_vel=tuple(nrmse(fitness.vel, v[0]).tolist()),
        model="rigid" if superstructure is None else "flexible",
        superstructure=superstructure,
        derived=derived,
        weak_directions=weak,
        bound_sensitivity=_bound_sensitivity(fitness, space, np.asarray(result.best_x), result.best_f),
        wall_s=wall,
    )


def _weak_directions(fitness, space: ParameterSpace, x: np.ndarray) -> tuple[str, ...]:
    """Weak directions of the fitness at ``x`` among the parameters not on a bound.

    A parameter on its bound (ζ = 0, typically) has a one-sided fitness: its curvature says
    nothing about identifiability, so it is held at its value.
    """
    free = [i for i, side in enumerate(space.on_bound(x)) if side is None]
    if len(free) < 2:
        return ()
    sub = ParameterSpace(tuple(space.names[i] for i in free), tuple(x[free]),
                         tuple(space.lower[i] for i in free), tuple(space.upper[i] for i in free))

    def restricted(Z: np.ndarray) -> np.ndarray:
        X = np.tile(x, (len(Z), 1))
        X[:, free] = Z
        return fitness(X)

    return local_sensitivity(restricted, sub, x[free]).weak_directions()


def _bound_sensitivity(fitness, space: ParameterSpace, x: np.ndarray, f_best: float) -> dict[str, float]:
    """Relative fitness rise for a step of 1 % of the range inward, per parameter on a bound."""
    sides = space.on_bound(x)
    idx = [i for i, side in enumerate(sides) if side is not None]
    if not idx:
        return {}
    X = np.tile(x, (len(idx), 1))
    for row, i in enumerate(idx):
        X[row, i] += (0.01 if sides[i] == "lower" else -0.01) * space.span[i]
    F = np.asarray(fitness(X), dtype=float)
    return {_RATIO_OF[space.names[i]]: float(F[row] / f_best - 1) for row, i in enumerate(idx)}


def fitness_profile(fitness, space: ParameterSpace, x, names: tuple[str, ...], rel_span: float = 0.2,
                    n: int = 11) -> tuple[np.ndarray, ...]:
    """Fitness on a grid around ``x`` along one or two parameters, the others held.

    Parameters
    ----------
    fitness : callable
        Batched fitness (e.g. :class:`IsolationFitness`).
    space : ParameterSpace
    x : sequence of float
        Centre (physical or ratio units of ``space``).
    names : tuple of str
        One or two parameter names of ``space`` (e.g. ``("muN/m", "zeta")``).
    rel_span : float
        Half-width of the grid as a fraction of the bound range, clipped to the bounds.
    n : int
        Grid points per parameter.

    Returns
    -------
    tuple
        The grid values of each named parameter, then the fitness of shape (n,) or (n, n).
    """
    if not 1 <= len(names) <= 2:
        raise ConfigError(f"fitness_profile: give one or two parameter names, got {names}")
    x = np.asarray(x, dtype=float)
    idx = [space.index(name) for name in names]
    grids = []
    for i in idx:
        half = rel_span * space.span[i]
        grids.append(np.linspace(max(space.lower[i], x[i] - half), min(space.upper[i], x[i] + half), n))
    mesh = np.meshgrid(*grids, indexing="ij")
    X = np.tile(x, (mesh[0].size, 1))
    for i, g in zip(idx, mesh):
        X[:, i] = g.ravel()
    return (*grids, np.asarray(fitness(X)).reshape(mesh[0].shape))
