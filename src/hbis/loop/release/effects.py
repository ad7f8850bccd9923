"""Candidate building-level effects of a release test, and the engine run of an augmented model.

An effect is a frozen description (:class:`ReleaseEffect`): a name, what it means physically, its
parameters with units, bounds and start (:class:`EffectParameter`), and how it enters the model —
either ``augment(building, values) -> Building`` (a device or a DOF the engine simulates) or
``sense(channels, values, dt) -> channels`` (a transformation of one simulated channel: a sensor
effect). Every effect but the appendage (which always adds a DOF) has values at which it is the
base model: μ_min/μ_max = 1, μ_s/μ = 1, ζ_b = 0, r = 1, τ = 0, g = 1 (tested).

The base model is the identified full building of :func:`hbis.identify.synthesis.full_building`:
one lumped bilinear rubber group (16 bearings), one Coulomb slider group of force μN, a linear
viscous damper (stage-1 ζ) on the base, and the λ-scaled superstructure. Library
(:func:`release_library`):

``velocity_friction``
    μ(v) = μ_max − (μ_max − μ_min)·exp(−|v|/v_ref) (PTFE–steel law) with the identified μ as μ_max:
    parameters μ_min/μ_max [-] and v_ref [m/s]; breakaway at μ_min
    (:class:`hbis.model.VelocityDependentSliders`).
``breakaway_friction``
    Static coefficient μ_s above the sliding μ: parameter μ_s/μ [-].
``bearing_viscosity``
    Extra linear viscous damping in the bearings, c = 2 ζ_b √(n k0 m): parameter ζ_b [-]. The base
    model's stage-1 ζ is the same device, so on a stage-1 model it can only explain a residual when
    ζ was held; it stays in the library for base models without a damper.
``second_rubber``
    Smooth hysteresis: a fraction f of the rubber (k0, k1 and Q scaled by f) in a second parallel
    elasto-plastic group whose yield displacement is r·u_y: parameters f [-], r [-].
``appendage``
    An additional structural DOF: a mass m_a = β·m on a spring-damper at the roof (frequency f_a,
    damping ζ_a), taken from the base mass so that the total mass stays: β [-], f_a [Hz], ζ_a [-].
``lag:<channel>``, ``gain:<channel>``
    Sensor effects on one compared channel: a time lag τ [s] (model channel read at t − τ) and a
    gain error g [-].

Amplitude-dependent rubber stiffness is not an effect of one model: each test's isolation is
refitted (:mod:`hbis.loop.release.diagnose`), and the per-test stiffness is regressed on the
amplitude there.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from hbis.engine import Release
from hbis.engine.batch import simulate_release
from hbis.errors import ConfigError, ModelError
from hbis.model import (
    BilinearBearing,
    Building,
    CoulombSliders,
    Superstructure,
    VelocityDependentSliders,
    ViscousDamper,
)

__all__ = [
    "EffectParameter",
    "ReleaseEffect",
    "AppliedEffect",
    "release_library",
    "superstructure_scale",
    "sensor_effects",
    "model_effects",
    "augmented_building",
    "simulate_channels",
]


@dataclass(frozen=True)
class EffectParameter:
    """One physical parameter of an effect.

    Attributes
    ----------
    name, unit, meaning : str
    lower, upper : float
        Search bounds (physical units).
    start : float
        Start of the search, inside the bounds: a moderate effect, away from the values at which
        the effect is the base model (there its other parameters are flat directions).
    log : bool
        Search in log coordinates (ranges spanning decades).
    """

    name: str
    unit: str
    lower: float
    upper: float
    start: float
    meaning: str
    log: bool = False

    def __post_init__(self):
        if not (math.isfinite(self.lower) and math.isfinite(self.upper) and self.lower < self.upper):
            raise ConfigError(f"effect parameter {self.name}: bounds [{self.lower}, {self.upper}] are not an interval")
        if not self.lower <= self.start <= self.upper:
            raise ConfigError(f"effect parameter {self.name}: start {self.start} outside [{self.lower}, {self.upper}]")
        if self.log and self.lower <= 0:
            raise ConfigError(f"effect parameter {self.name}: log search needs lower > 0, got {self.lower}")


@dataclass(frozen=True)
class ReleaseEffect:
    """A candidate effect (see the module notes).

    Attributes
    ----------
    name : str
    family : str
        ``"friction"``, ``"rubber"``, ``"damping"``, ``"structure"`` or ``"sensor"``.
    description : str
        Physical meaning and signature, with units.
    parameters : tuple of EffectParameter
    augment : callable or None
        ``augment(building, values) -> Building`` for model effects.
    sense : callable or None
        ``sense(channels, values, dt) -> channels`` for sensor effects (``channels`` a dict of
        name → array (n_candidates, n_samples)).
    feature : callable or None
        ``feature(u, v, values) -> ndarray``: the shape of the isolation force the effect adds
        along a base motion u [m], v [m/s], up to a factor (the regressor of the force residual).
    """

    name: str
    family: str
    description: str
    parameters: tuple[EffectParameter, ...]
    augment: Callable[[Building, Mapping[str, float]], Building] | None = None
    sense: Callable[[dict, Mapping[str, float], float], dict] | None = None
    feature: Callable[[np.ndarray, np.ndarray, Mapping[str, float]], np.ndarray] | None = None

    def __post_init__(self):
        if (self.augment is None) == (self.sense is None):
            raise ConfigError(f"effect {self.name}: give exactly one of augment (model) or sense (sensor)")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    def start(self) -> dict[str, float]:
        return {p.name: p.start for p in self.parameters}


@dataclass(frozen=True)
class AppliedEffect:
    """An effect with its parameter values (physical units)."""

    effect: ReleaseEffect
    values: Mapping[str, float]

    def as_dict(self) -> dict:
        """``{name, description, parameters: {p: {value, unit, meaning}}}``."""
        return {"name": self.effect.name, "description": self.effect.description,
                "parameters": {p.name: {"value": float(self.values[p.name]), "unit": p.unit, "meaning": p.meaning}
                               for p in self.effect.parameters}}


# ---------------------------------------------------------------------------------------------
# model effects


def _sliders(building: Building) -> CoulombSliders | VelocityDependentSliders:
    if len(building.sliders) != 1:
        raise ModelError(f"friction effects need one slider group on the base, the model has {len(building.sliders)}")
    return building.sliders[0]


def _velocity_friction(building: Building, v: Mapping[str, float]) -> Building:
    s = _sliders(building)
    mu_max = s.mu if isinstance(s, CoulombSliders) else s.mu_max
    mu_min = v["mu_min_ratio"] * mu_max
    new = VelocityDependentSliders(mu_min, mu_max, v["v_ref_mps"], s.axial_load_kN, s.count, s.dof)
    return dataclasses.replace(building, sliders=(new,))


def _breakaway_friction(building: Building, v: Mapping[str, float]) -> Building:
    s = _sliders(building)
    if isinstance(s, CoulombSliders):
        new = VelocityDependentSliders(s.mu, s.mu, 1.0, s.axial_load_kN, s.count, s.dof,
                                       mu_static=v["mu_static_ratio"] * s.mu)
    else:
        new = dataclasses.replace(s, mu_static=v["mu_static_ratio"] * s.mu_min)
    return dataclasses.replace(building, sliders=(new,))


def _bearing_viscosity(building: Building, v: Mapping[str, float]) -> Building:
    k = sum(b.k_e for b in building.bearings)
    c = 2 * v["zeta_b"] * math.sqrt(k * building.total_mass)
    return dataclasses.replace(building, dampers=building.dampers + (ViscousDamper(c),))


def _second_rubber(building: Building, v: Mapping[str, float]) -> Building:
    if not building.bearings:
        raise ModelError("second_rubber needs a rubber group in the base model")
    b = building.bearings[0]
    f, r = v["fraction"], v["uy_ratio"]
    main = BilinearBearing(b.k0 * (1 - f), b.k1 * (1 - f), b.Q * (1 - f), b.count, b.dof)
    second = BilinearBearing(b.k0 * f, b.k1 * f, r * b.u_y * (b.k0 - b.k1) * f, b.count, b.dof)
    return dataclasses.replace(building, bearings=(main, second) + building.bearings[1:])


def _appendage(building: Building, v: Mapping[str, float]) -> Building:
    ss = building.superstructure
    if ss is None:
        raise ModelError("appendage needs a superstructure (the roof to hang it on)")
    m_a = v["mass_ratio"] * building.total_mass
    if not building.base_mass - m_a > 0:
        raise ModelError(f"appendage of {m_a:.1f} t exceeds the base mass {building.base_mass:.1f} t")
    w = 2 * math.pi * v["freq_hz"]
    k_a, c_a = m_a * w**2, 2 * v["zeta_a"] * m_a * w
    n = ss.n_floors
    K, C = np.zeros((n + 1, n + 1)), np.zeros((n + 1, n + 1))
    K[:n, :n], C[:n, :n] = ss.K, ss.C
    link = np.zeros(n + 1)
    link[n - 1], link[n] = -1.0, 1.0
    K += k_a * np.outer(link, link)
    C += c_a * np.outer(link, link)
    new = Superstructure(np.append(ss.masses, m_a), K, C)
    return dataclasses.replace(building, base_mass=building.base_mass - m_a, superstructure=new)


def _scale_superstructure(building: Building, v: Mapping[str, float]) -> Building:
    ss = building.superstructure
    if ss is None:
        raise ModelError("superstructure_scale needs a superstructure")
    extra = (v["scale"] - 1) * float(ss.masses.sum())
    if not building.base_mass - extra > 0:
        raise ModelError(f"superstructure scale {v['scale']:.3f} leaves no base mass")
    return dataclasses.replace(building, base_mass=building.base_mass - extra, superstructure=ss.scaled(v["scale"]))


def superstructure_scale() -> ReleaseEffect:
    """The base model's own refinement, not a candidate: the superstructure mass scale λ (Eq 4.39)
    times a factor s, the base mass taking the difference (total mass kept). The synthesis
    calibrates λ on the floor response of the stage-1 isolation; the loop refits s with every
    model, because the isolation it refits changes the motion the floors ride on."""
    return ReleaseEffect(
        "superstructure_scale", "structure", "superstructure masses, K_ss and C_ss times s (base mass takes the rest)",
        (EffectParameter("scale", "-", 0.67, 1.5, 1.0, "factor on the synthesis' superstructure scale", log=True),),
        augment=_scale_superstructure)


def model_effects() -> tuple[ReleaseEffect, ...]:
    """The model (device / DOF) effects of the library."""
    P = EffectParameter
    return (
        ReleaseEffect(
            "velocity_friction", "friction",
            "slider friction rising with slip speed, mu(v) = mu_max - (mu_max - mu_min) exp(-|v|/v_ref); "
            "mu_max = identified mu, breakaway at mu_min",
            (P("mu_min_ratio", "-", 0.05, 1.0, 0.8, "mu_min/mu_max: friction at rest over friction at speed"),
             P("v_ref_mps", "m/s", 0.002, 0.3, 0.03, "slip speed of the transition", log=True)),
            augment=_velocity_friction,
            feature=lambda u, v, p: np.sign(v) * (1 - np.exp(-np.abs(v) / p["v_ref_mps"]))),
        ReleaseEffect(
            "breakaway_friction", "friction",
            "static (breakaway) friction above the sliding one: a stuck slider holds mu_s N",
            (P("mu_static_ratio", "-", 1.0, 3.0, 1.2, "mu_s/mu: breakaway over sliding coefficient"),),
            augment=_breakaway_friction),
        ReleaseEffect(
            "bearing_viscosity", "damping",
            "extra linear viscous damping in the bearings, c = 2 zeta_b sqrt(n k0 m)",
            (P("zeta_b", "-", 0.0, 0.05, 0.002, "added damping ratio on the elastic stiffness"),),
            augment=_bearing_viscosity, feature=lambda u, v, p: v),
        ReleaseEffect(
            "second_rubber", "rubber",
            "smooth hysteresis: a fraction f of the rubber yields at r u_y in a second parallel "
            "elasto-plastic group",
            (P("fraction", "-", 0.02, 0.6, 0.2, "share of the rubber in the second group"),
             P("uy_ratio", "-", 0.1, 10.0, 0.4, "its yield displacement over u_y", log=True)),
            augment=_second_rubber),
        ReleaseEffect(
            "appendage", "structure",
            "an additional structural DOF: mass beta m on a spring-damper at the roof (frequency f_a, damping zeta_a)",
            (P("mass_ratio", "-", 0.002, 0.1, 0.01, "appendage mass over building mass", log=True),
             P("freq_hz", "Hz", 0.5, 30.0, 3.0, "its natural frequency on a fixed roof", log=True),
             P("zeta_a", "-", 0.002, 0.2, 0.02, "its damping ratio", log=True)),
            augment=_appendage),
    )


# ---------------------------------------------------------------------------------------------
# sensor effects


def _lag(channel: str):
    def sense(ch: dict, v: Mapping[str, float], dt: float) -> dict:
        x = ch[channel]
        t = np.arange(x.shape[-1]) * dt
        shifted = np.stack([np.interp(t - v["lag_s"], t, row) for row in x.reshape(-1, x.shape[-1])])
        return {**ch, channel: shifted.reshape(x.shape)}
    return sense


def _gain(channel: str):
    def sense(ch: dict, v: Mapping[str, float], dt: float) -> dict:
        return {**ch, channel: ch[channel] * v["gain"]}
    return sense


def sensor_effects(channels: Sequence[str]) -> tuple[ReleaseEffect, ...]:
    """Time-lag and gain effects of each compared channel."""
    P = EffectParameter
    out = []
    for c in channels:
        out.append(ReleaseEffect(
            f"lag:{c}", "sensor", f"channel {c} lags the motion by tau (model read at t - tau)",
            (P("lag_s", "s", -0.03, 0.03, 0.0, f"time lag of {c}"),), sense=_lag(c)))
        out.append(ReleaseEffect(
            f"gain:{c}", "sensor", f"channel {c} reads g times the motion (calibration error)",
            (P("gain", "-", 0.7, 1.4, 1.0, f"gain of {c}"),), sense=_gain(c)))
    return tuple(out)


def release_library(channels: Sequence[str]) -> tuple[ReleaseEffect, ...]:
    """Every candidate: the model effects and the sensor effects of ``channels``."""
    return model_effects() + sensor_effects(channels)


# ---------------------------------------------------------------------------------------------
# simulation


def augmented_building(building: Building, effects: Sequence[AppliedEffect]) -> Building:
    """Apply the model effects in order (sensor effects do not change the building)."""
    for a in effects:
        if a.effect.augment is not None:
            building = a.effect.augment(building, a.values)
    return building


def simulate_channels(buildings: Sequence[Building], u0: float, dt: float, n_samples: int,
                      channel_levels: Mapping[str, tuple[str, int]], ramp_s: float = 0.02) -> dict[str, np.ndarray]:
    """Compared channels of the release tests of ``buildings`` (:func:`hbis.engine.batch.simulate_release`).

    Parameters
    ----------
    buildings : sequence of Building
        Candidates, of any topologies.
    u0 : float
        Push displacement, m.
    dt : float
        Sampling interval of the records = time step, s.
    n_samples : int
    channel_levels : mapping
        Channel name → (quantity, level): quantity ``"disp"`` (m), ``"vel"`` (m/s) or ``"acc"``
        (absolute, m/s²) of DOF ``level`` (0 = base).
    ramp_s : float
        Release ramp, s.

    Returns
    -------
    dict
        Channel name → array (n_candidates, n_samples); NaN rows for candidates whose MLF
        matrix is not positive definite.
    """
    n_levels = 1 + max(level for _, level in channel_levels.values())
    res = simulate_release(buildings, Release(u0, ramp_s), dt, n_samples, n_levels)
    fields = {"disp": res.u, "vel": res.v, "acc": res.a_abs}
    return {name: fields[q][:, level] for name, (q, level) in channel_levels.items()}
