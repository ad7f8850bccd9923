"""Candidate building-level effects of a release test, and the engine run of an augmented model.

An effect is a frozen description (:class:`ReleaseEffect`): a name, its family
(:data:`hbis.loop.core.FAMILIES`), what it means physically, its parameters with units, bounds
and null value (:class:`hbis.loop.core.EffectParameter`), and how it enters the model — either
``augment(building, values) -> Building`` (a device or a DOF the engine simulates) or
``sense(channels, values, dt) -> channels`` (a transformation of one simulated channel: a sensor
effect). At its null values every effect is the base model (tested); an added DOF's null is its
smallest mass, a DOF the sensors do not see.

The base model is the identified full building of :func:`hbis.identify.synthesis.full_building`:
one lumped bilinear rubber group, one Coulomb slider group and the λ-scaled superstructure, without
stage 1's viscous damper (the loop holds ζ at 0: linear damping in the isolation is the candidate
``bearing_viscosity``, which a per-test ζ would absorb). Library (:func:`release_library`):

``velocity_friction`` (friction.velocity)
    μ(v) = μ_max − (μ_max − μ_min)·exp(−|v|/v_ref), the PTFE–steel law, with the identified μ as
    μ_max: parameters μ_min/μ_max [-] and v_ref [m/s]; breakaway at μ_min.
``breakaway_friction`` (friction.breakaway)
    Static coefficient μ_s above the sliding μ: parameter μ_s/μ [-].
``bearing_viscosity`` (structure.damping)
    Linear viscous damping in the bearings, c = 2 ζ_b √(n k0 m) on every test: parameter ζ_b [-].
``second_rubber`` (rubber.smooth_hysteresis)
    A gradual yield: a fraction f of the rubber (k0 and k1 scaled by f) in a second parallel
    elasto-plastic group that yields at r times the displacement of the rest, the total
    characteristic strength Q kept (so the backbone at large displacement is the base model's,
    which the isolation ratios have fitted, and only the shape of the yield changes): parameters
    f [-], r [-].
``distributed_rubber`` (rubber.smooth_hysteresis)
    A smooth yield: the fraction f in 4 groups whose yield displacements spread log-uniformly
    from r_low ≤ 1 to r_high ≥ 1 times the rest's, around the identified yield (a bilinear fit to
    a rubber of many yield displacements puts its one yield among them), Q kept: parameters f,
    r_low, r_high [-]. A second group fitted at one amplitude is a chord of such a backbone that
    does not hold at another (docs/loop_release.md, A spread of yield displacements).
``maxwell_rubber`` (rubber.viscoelastic)
    A Maxwell branch in the rubber: a spring k_M = κ·k1 (all bearings) in series with a dashpot
    c_M = τ·k_M, through an internal node of negligible mass (10⁻⁵ of the building): parameters
    κ [-], τ [s].
``stiffening_rubber`` (rubber.stiffening)
    Large-strain stiffening: a nonlinear elastic spring beside the bearings,
    F = κ k1 u_s sign(u) max(|u|/u_s − 1, 0)² (:class:`hbis.model.StiffeningSpring`, k1 of all
    bearings), nothing below the onset displacement u_s: parameters κ [-], u_s [m], the onset
    within 0.2–1 times the largest push displacement of the training tests (above it the record
    shows nothing; far below it the form is a hardening from the first millimetres, another
    basin of the fit that the held-out test does not confirm: docs/loop_release.md). The square
    gives a gradual onset; the secant stiffness of the excess at |u| = 2 u_s is κ k1.
``dof:<level>`` (structure.dof)
    An additional structural DOF on a level (base slab, a floor, the roof): a mass β·m on a
    spring-damper (frequency f_a on a fixed level, damping ζ_a), taken from that level's mass so
    that the total mass stays: β [-], f_a [Hz], ζ_a [-]. Its fit frees the superstructure's modal
    frequencies too (``interacts``): stage 2 has absorbed the DOF into the modes it identified.
``superstructure_damping`` (base)
    Not an effect: stage 2's first-mode damping ratio times a factor [-], a candidate of the
    first round that, accepted, refines the base (stage 2 reads it within about a tenth).
``gain_lag:<channel>`` (sensor.gain_lag), ``offset:<channel>`` (sensor.offset)
    Sensor effects on one compared channel: a gain g [-] with a time lag τ [s] (model read at
    t − τ), and a constant offset [channel unit].

Amplitude-dependent rubber stiffness (rubber.amplitude) is not an effect of one model: each
test's isolation is refitted (:mod:`hbis.loop.release.diagnose`), and the per-test stiffness is
regressed on the amplitude there. Pressure-dependent friction (friction.pressure) cannot be told
from a constant μ in a release test, where the sliders' axial load does not change; its signature
is a μ that differs between tests, which the per-test isolation absorbs and the report shows.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from hbis.engine import Release
from hbis.engine.batch import simulate_release
from hbis.errors import ConfigError, ModelError
from hbis.loop.core import FAMILIES, EffectParameter
from hbis.model.sensors import SensorEffect
from hbis.model import (
    BilinearBearing,
    Building,
    CoulombSliders,
    StiffeningSpring,
    VelocityDependentSliders,
    ViscousDamper,
)

__all__ = [
    "EffectParameter",
    "ReleaseEffect",
    "AppliedEffect",
    "RecordScales",
    "release_library",
    "superstructure_scale",
    "superstructure_modes",
    "sensor_effects",
    "sensor_model",
    "model_effects",
    "augmented_building",
    "with_node",
    "with_stiffening_exponent",
    "simulate_channels",
]


@dataclass(frozen=True)
class ReleaseEffect:
    """A candidate effect (see the module notes).

    Attributes
    ----------
    name : str
    family : str
        A key of :data:`hbis.loop.core.FAMILIES` (``"base"`` for the base model's own refinements).
    description : str
        Physical meaning, with units.
    parameters : tuple of EffectParameter
    augment : callable or None
        ``augment(building, values) -> Building`` for model effects.
    sense : callable or None
        ``sense(channels, values, dt) -> channels`` for sensor effects (``channels`` a dict of
        name → array (n_candidates, n_samples)).
    interacts : tuple of str
        What else its fit involves: ``"superstructure"`` frees the modal frequencies too;
        ``"isolation"`` says the isolation ratios absorb the effect, so that they must move far as
        it grows and its probe also starts at sizes that matter (``probe_spread`` of
        :class:`hbis.loop.release.diagnose.ReleaseSettings`).
    channel : str or None
        The compared channel a sensor effect reads.
    also : tuple of str
        Other families whose mechanism this form is as well (one form, two readings): when the
        effect is added, the diagnosis says "family or also" (:class:`hbis.loop.core.Ambiguity`).
    also_at : callable or None
        ``also_at(values, scales) -> {family: why}``: the other families whose mechanism the form
        becomes at these parameter values over records of these :class:`RecordScales`.
    """

    name: str
    family: str
    description: str
    parameters: tuple[EffectParameter, ...]
    augment: Callable[[Building, Mapping[str, float]], Building] | None = None
    sense: Callable[[dict, Mapping[str, float], float], dict] | None = None
    interacts: tuple[str, ...] = ()
    channel: str | None = None
    also: tuple[str, ...] = ()
    also_at: Callable[[Mapping[str, float], "RecordScales"], dict[str, str]] | None = None

    def __post_init__(self):
        if (self.augment is None) == (self.sense is None):
            raise ConfigError(f"effect {self.name}: give exactly one of augment (model) or sense (sensor)")
        for family in (self.family, *self.also):
            if family != "base" and family not in FAMILIES:
                raise ConfigError(f"effect {self.name}: unknown family {family!r}; known: {sorted(FAMILIES)}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    def start(self) -> dict[str, float]:
        """The probe's start: every parameter at its null value (:attr:`EffectParameter.start`)."""
        return {p.name: p.start for p in self.parameters}


@dataclass(frozen=True)
class AppliedEffect:
    """An effect with its parameter values (physical units)."""

    effect: ReleaseEffect
    values: Mapping[str, float]

    def as_dict(self) -> dict:
        """``{name, family, also_families, description, signature, parameters: {p: {value, unit, meaning,
        bounds, null}}}``."""
        e = self.effect
        return {"name": e.name, "family": e.family, "also_families": list(e.also), "description": e.description,
                "signature": FAMILIES.get(e.family, ""),
                "parameters": {p.name: p.as_dict(self.values[p.name]) for p in e.parameters}}


@dataclass(frozen=True)
class RecordScales:
    """What the training records span, for the readings of a fitted effect (``also_at``).

    Attributes
    ----------
    peak_speed_mps : float
        The fastest base slip speed of the records [m/s].
    motion_s : float
        The longest motion after the release [s] (the record's length if it does not stop).
    """

    peak_speed_mps: float
    motion_s: float


def _velocity_law_reads(v: Mapping[str, float], s: RecordScales) -> dict[str, str]:
    # mu(v) = mu_max - (mu_max - mu_min) exp(-v/v_ref) over 0 <= v <= v_peak <= v_ref stays within
    # 12 % of its rise of the chord (docs/loop_release.md): Coulomb friction plus a dashpot
    if v["mu_min_ratio"] < 1.0 and v["v_ref_mps"] >= s.peak_speed_mps:
        return {"structure.damping": f"its transition speed v_ref {v['v_ref_mps']:.3g} m/s is above the records' "
                                     f"fastest slip ({s.peak_speed_mps:.3g} m/s): over them the law is Coulomb "
                                     "friction at mu_min plus a dashpot (within 12 % of its rise)"}
    return {}


def _branch_reads(v: Mapping[str, float], s: RecordScales) -> dict[str, str]:
    if v["stiffness_ratio"] > NULL_RATIO and v["tau_s"] >= s.motion_s:
        return {"rubber.amplitude": f"its relaxation time {v['tau_s']:.3g} s is not shorter than the motion "
                                    f"({s.motion_s:.3g} s): within the records the branch is a spring about the "
                                    "released position, a stiffness that remembers where the rubber was held"}
    return {}


# ---------------------------------------------------------------------------------------------
# model effects


def _sliders(building: Building) -> CoulombSliders | VelocityDependentSliders:
    if len(building.sliders) != 1:
        raise ModelError(f"friction effects need one slider group on the base, the model has "
                         f"{len(building.sliders)}")
    return building.sliders[0]


def _velocity_friction(building: Building, v: Mapping[str, float]) -> Building:
    s = _sliders(building)
    mu_max = s.mu if isinstance(s, CoulombSliders) else s.mu_max
    mu_min = v["mu_min_ratio"] * mu_max
    # breakaway at mu_min, unless the model already holds its own breakaway coefficient
    mu_s = s.mu_static if isinstance(s, VelocityDependentSliders) and s.mu_static != s.mu_min else mu_min
    new = VelocityDependentSliders(mu_min, mu_max, v["v_ref_mps"], s.axial_load_kN, s.count, s.dof, mu_static=mu_s)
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


#: Groups of the distributed yield (``distributed_rubber``): a discretisation of a continuous
#: spread of yield displacements. The kernel's cost per step grows with the plastic groups on a
#: DOF, slowly up to five (a rubber of 5 groups: 1.4 times one group), then steeply (7: 10 times).
DISTRIBUTED_GROUPS = 4


def _rubber_groups(building: Building, f: float, ratios: Sequence[float], name: str) -> Building:
    """``building`` with a fraction ``f`` of its rubber (k0, k1) split equally into groups that
    yield at ``ratios`` times the displacement of the rest; the groups' strengths add up to the
    identified Q, so the backbone at large displacement is kept."""
    if not building.bearings:
        raise ModelError(f"{name} needs a rubber group in the base model")
    b = building.bearings[0]
    r = np.asarray(ratios, dtype=float)
    keep = 1.0 / (1 - f + f * r.mean())
    w = f / r.size
    main = BilinearBearing(b.k0 * (1 - f), b.k1 * (1 - f), b.Q * (1 - f) * keep, b.count, b.dof)
    groups = tuple(BilinearBearing(b.k0 * w, b.k1 * w, x * b.Q * w * keep, b.count, b.dof) for x in r)
    return dataclasses.replace(building, bearings=(main,) + groups + building.bearings[1:])


def _second_rubber(building: Building, v: Mapping[str, float]) -> Building:
    if v["uy_ratio"] == 1.0:  # the same yield: one bilinear group, the base model itself
        return building
    return _rubber_groups(building, v["fraction"], (v["uy_ratio"],), "second_rubber")


def _distributed_rubber(building: Building, v: Mapping[str, float]) -> Building:
    lo, hi = v["uy_low"], v["uy_high"]
    if lo == 1.0 and hi == 1.0:  # every group at the rest's yield: the base model itself
        return building
    return _rubber_groups(building, v["fraction"], np.geomspace(lo, hi, DISTRIBUTED_GROUPS), "distributed_rubber")


def _base_k1(building: Building) -> float:
    """Post-yield stiffness of all the bearings on the base [kN/m]: the scale of the rubber effects'
    added stiffnesses (a stiffening spring, a Maxwell branch)."""
    return sum(b.k1 * b.count for b in building.bearings if b.dof == 0)


#: Shape n of the candidate's stiffening onset (:func:`hbis.model.devices.stiffening_force`): 2, a
#: gradual onset between the trilinear backbone (1) and a steep one (3 and above), none of which a
#: release test's few cycles above the onset could tell apart from the others by the exponent alone.
STIFFENING_EXPONENT = 2.0


def _stiffening_rubber(building: Building, v: Mapping[str, float], exponent: float = STIFFENING_EXPONENT
                       ) -> Building:
    if v["stiffness_ratio"] <= NULL_RATIO:
        return building
    spring = StiffeningSpring(v["stiffness_ratio"] * _base_k1(building), v["onset_m"], exponent)
    return dataclasses.replace(building, springs=building.springs + (spring,))


#: Other onset shapes the stiffening is refitted with once it is added, to say whether the
#: training tests fix the shape (:func:`hbis.loop.release.diagnose.shape_finding`).
OTHER_STIFFENING_EXPONENTS = (1.0, 3.0)


def with_stiffening_exponent(e: ReleaseEffect, exponent: float) -> ReleaseEffect:
    """The ``stiffening_rubber`` candidate ``e`` with another onset shape ``exponent``."""
    return dataclasses.replace(e, augment=functools.partial(_stiffening_rubber, exponent=float(exponent)))


def with_node(building: Building, level: int, mass: float, k: float, c_link: float, c_ground: float) -> Building:
    """``building`` with a DOF of ``mass`` [t] linked to ``level`` (0 = base slab) by a spring ``k``
    [kN/m] and a dashpot ``c_link`` [kN·s/m], and to the ground by a dashpot ``c_ground``; the
    mass is taken from the level's own, so that the total mass stays."""
    ss = building.superstructure
    if ss is None:
        raise ModelError("an added DOF needs a superstructure")
    node = ss.with_node(level, mass, k, c_link)
    base = building.base_mass
    if level == 0:
        base -= mass
        if not base > 0:
            raise ModelError(f"an added DOF of {mass:.1f} t exceeds the base mass {building.base_mass:.1f} t")
    dampers = building.dampers + ((ViscousDamper(c_ground, dof=node.n_floors),) if c_ground > 0 else ())
    return dataclasses.replace(building, base_mass=base, superstructure=node, dampers=dampers)


#: Mass or stiffness ratio at and below which an added DOF or a Maxwell branch is left out: the
#: null value of those parameters, so that the probe starts from the base model itself.
NULL_RATIO = 1e-5


def _added_dof(level: int):
    def augment(building: Building, v: Mapping[str, float]) -> Building:
        if v["mass_ratio"] <= NULL_RATIO:
            return building
        m_a = v["mass_ratio"] * building.total_mass
        w = 2 * math.pi * v["freq_hz"]
        return with_node(building, level, m_a, m_a * w**2, 2 * v["zeta_a"] * m_a * w, 0.0)
    return augment


#: Mass of the Maxwell branch's internal node, as a fraction of the building mass: small enough
#: that its own frequency lies far above the records' band.
MAXWELL_NODE_FRACTION = 1e-5


def _maxwell_rubber(building: Building, v: Mapping[str, float]) -> Building:
    if v["stiffness_ratio"] <= NULL_RATIO:
        return building
    k_m = v["stiffness_ratio"] * _base_k1(building)
    return with_node(building, 0, MAXWELL_NODE_FRACTION * building.total_mass, k_m, 0.0, v["tau_s"] * k_m)


def _retune_modes(building: Building, v: Mapping[str, float]) -> Building:
    ss = building.superstructure
    if ss is None:
        raise ModelError("superstructure_modes needs a superstructure")
    f = np.array([v[f"f{i + 1}_factor"] for i in range(ss.n_floors)])
    if np.all(f == 1.0):  # the null: the building itself, not its round-off through the modes
        return building
    return dataclasses.replace(building, superstructure=ss.retuned(f))


def _redamp_first_mode(building: Building, v: Mapping[str, float]) -> Building:
    ss = building.superstructure
    if ss is None:
        raise ModelError("superstructure_damping needs a superstructure")
    if v["zeta1_factor"] == 1.0:  # the null: the building itself
        return building
    g = np.ones(ss.n_floors)
    g[0] = v["zeta1_factor"]
    return dataclasses.replace(building, superstructure=ss.retuned(np.ones(ss.n_floors), g))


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
        "superstructure_scale", "base", "superstructure masses, K_ss and C_ss times s (base mass takes the rest)",
        (EffectParameter("scale", "-", 0.67, 1.5, 1.0, "factor on the synthesis' superstructure scale", log=True),),
        augment=_scale_superstructure)


def superstructure_modes(n_floors: int) -> ReleaseEffect:
    """A base refinement freed with effects that interact with the superstructure: each fixed-base
    mode's frequency times a factor (modes, masses and modal damping ratios kept)."""
    return ReleaseEffect(
        "superstructure_modes", "base", "each fixed-base modal frequency of the superstructure times a factor",
        tuple(EffectParameter(f"f{i + 1}_factor", "-", 0.7, 1.4, 1.0, f"factor on the frequency of mode {i + 1}",
                              log=True) for i in range(n_floors)),
        augment=_retune_modes)


def superstructure_damping() -> ReleaseEffect:
    """A refinement of the base model, a candidate of the first round: the first fixed-base mode's
    damping ratio of stage 2 times a factor. Stage 2 reads it from the 2-s window after the
    release, where the accelerometer noise moves it by a tenth of itself from test to test; held
    fixed, it let a heavily damped DOF stand in for the error. Accepted, it is reported with the
    base's refinements, not as an effect (docs/loop_release.md, Stage 2's damping in the base)."""
    return ReleaseEffect(
        "superstructure_damping", "base", "the first fixed-base mode's damping ratio of the superstructure times a factor",
        (EffectParameter("zeta1_factor", "-", 0.5, 2.0, 1.0, "factor on the damping ratio of mode 1", log=True),),
        augment=_redamp_first_mode)


def _level_name(level: int, n_floors: int) -> str:
    return "base" if level == 0 else "roof" if level == n_floors else f"floor{level}"


#: Bounds of the stiffening onset, as fractions of the largest push displacement of the training tests.
ONSET_RANGE = (0.2, 1.0)


def model_effects(n_floors: int = 3, push_m: float = 0.1) -> tuple[ReleaseEffect, ...]:
    """The model (device / DOF) effects of the library, for a building of ``n_floors`` floors
    released from pushes up to ``push_m`` [m] (the scale of the stiffening onset's bounds)."""
    push = abs(float(push_m))
    if not (math.isfinite(push) and push > 0):
        raise ConfigError(f"model_effects: the push displacement must be finite and non-zero, got {push_m!r} m")
    P = EffectParameter
    dofs = tuple(ReleaseEffect(
        f"dof:{_level_name(level, n_floors)}", "structure.dof",
        f"an additional structural DOF on the {_level_name(level, n_floors)} (level {level}): mass beta m on a "
        "spring-damper (frequency f_a on a fixed level, damping zeta_a), taken from the level's mass",
        (P("mass_ratio", "-", NULL_RATIO, 0.1, NULL_RATIO, "added DOF mass over building mass (null: no DOF)",
           log=True),
         P("freq_hz", "Hz", 0.5, 30.0, None, "its natural frequency on a fixed level", log=True),
         P("zeta_a", "-", 0.002, 0.2, None, "its damping ratio", log=True)),
        augment=_added_dof(level), interacts=("superstructure",)) for level in range(n_floors + 1))
    return (
        ReleaseEffect(
            "velocity_friction", "friction.velocity",
            "slider friction rising with slip speed, mu(v) = mu_max - (mu_max - mu_min) exp(-|v|/v_ref); "
            "mu_max = identified mu, breakaway at mu_min",
            (P("mu_min_ratio", "-", 0.05, 1.0, 1.0, "mu_min/mu_max: friction at rest over friction at speed"),
             P("v_ref_mps", "m/s", 0.002, 0.3, None, "slip speed of the transition", log=True)),
            augment=_velocity_friction,
            also_at=_velocity_law_reads),
        ReleaseEffect(
            "breakaway_friction", "friction.breakaway",
            "static (breakaway) friction above the sliding one: a stuck slider holds mu_s N",
            (P("mu_static_ratio", "-", 1.0, 3.0, 1.0, "mu_s/mu: breakaway over sliding coefficient"),),
            augment=_breakaway_friction,
            # at ratios fitted without it, a slider that sticks harder can hold the building at a
            # stop it then never leaves: the ratios (muN, Q) must follow it
            interacts=("isolation",)),
        ReleaseEffect(
            "bearing_viscosity", "structure.damping",
            "linear viscous damping in the bearings, c = 2 zeta_b sqrt(n k0 m)",
            (P("zeta_b", "-", 0.0, 0.05, 0.0, "damping ratio on the elastic stiffness"),),
            augment=_bearing_viscosity,
            # a dashpot beside the rubber's spring is the Kelvin-Voigt solid: viscoelastic rubber
            # without relaxation
            also=("rubber.viscoelastic",)),
        ReleaseEffect(
            "second_rubber", "rubber.smooth_hysteresis",
            "gradual yield: a fraction f of the rubber in a second parallel elasto-plastic group yields at r "
            "times the displacement of the rest, the total strength Q kept",
            (P("fraction", "-", 0.02, 0.6, None, "share of the rubber in the second group"),
             P("uy_ratio", "-", 0.1, 10.0, 1.0, "its yield displacement over the rest's (null: the same yield)",
               log=True)),
            augment=_second_rubber,
            # two parallel elasto-plastic groups are an Iwan model: the secant stiffness (and the
            # damping) of a cycle change with its amplitude, the mechanism of rubber.amplitude
            also=("rubber.amplitude",)),
        ReleaseEffect(
            "distributed_rubber", "rubber.smooth_hysteresis",
            f"gradual yield over a spread of yield displacements: a fraction f of the rubber in "
            f"{DISTRIBUTED_GROUPS} parallel elasto-plastic groups yielding at ratios from r_low to r_high "
            "(log-uniform) of the rest's displacement, the total strength Q kept",
            (P("fraction", "-", 0.02, 0.6, None, "share of the rubber in the spread groups"),
             P("uy_low", "-", 0.1, 1.0, 1.0, "lowest yield displacement over the rest's (null: the same yield)",
               log=True),
             P("uy_high", "-", 1.0, 10.0, 1.0, "highest yield displacement over the rest's (null: the same yield)",
               log=True)),
            augment=_distributed_rubber,
            also=("rubber.amplitude",)),
        ReleaseEffect(
            "stiffening_rubber", "rubber.stiffening",
            "large-strain stiffening of the rubber: a nonlinear elastic spring beside the bearings, "
            "F = kappa k1 u_s sign(u) max(|u|/u_s - 1, 0)^2, nothing below the onset displacement u_s",
            (P("stiffness_ratio", "-", NULL_RATIO, 10.0, NULL_RATIO, "stiffness of the excess at twice the onset "
               "over the post-yield stiffness (null: no stiffening)", log=True),
             P("onset_m", "m", ONSET_RANGE[0] * push, ONSET_RANGE[1] * push, None,
               "displacement at which the stiffening starts")),
            augment=_stiffening_rubber,
            # each test's k1 and Q absorb a stiffening the test reaches: they must follow it
            interacts=("isolation",)),
        ReleaseEffect(
            "maxwell_rubber", "rubber.viscoelastic",
            "a Maxwell branch in the rubber: spring kappa k1 (all bearings) in series with a dashpot of "
            "relaxation time tau",
            (P("stiffness_ratio", "-", NULL_RATIO, 2.0, NULL_RATIO, "Maxwell spring over the post-yield "
               "stiffness (null: no branch)", log=True),
             P("tau_s", "s", 0.005, 5.0, None, "relaxation time c_M/k_M", log=True)),
            augment=_maxwell_rubber,
            # at the isolation frequency a branch is a stiffness and a loss at once, which each
            # test's k0, k1, Q and muN have absorbed: they must follow it far as it grows
            interacts=("isolation",),
            # a dashpot behind a spring: damping of the isolation that the model lacks, too
            also=("structure.damping",), also_at=_branch_reads),
    ) + dofs


# ---------------------------------------------------------------------------------------------
# sensor effects


def _gain_lag(channel: str):
    def sense(ch: dict, v: Mapping[str, float], dt: float) -> dict:
        return {**ch, channel: SensorEffect(channel, v["gain"], v["lag_s"]).apply(ch[channel], dt)}
    return sense


def _offset(channel: str):
    def sense(ch: dict, v: Mapping[str, float], dt: float) -> dict:
        return {**ch, channel: SensorEffect(channel, offset=v["offset"]).apply(ch[channel], dt)}
    return sense


def sensor_model(effects: Sequence[AppliedEffect]) -> tuple[SensorEffect, ...]:
    """The sensor effects among ``effects`` as :class:`hbis.model.sensors.SensorEffect` s, one per
    channel (gain, lag and offset of a channel combined), for a config file."""
    out: dict[str, dict[str, float]] = {}
    for a in effects:
        if a.effect.sense is not None:
            out.setdefault(a.effect.channel, {}).update(a.values)
    return tuple(SensorEffect(c, v.get("gain", 1.0), v.get("lag_s", 0.0), v.get("offset", 0.0)) for c, v in out.items())


#: Offset bounds per channel quantity, in SI units (m, m/s, m/s²): a few % of the twins' peaks.
_OFFSET_RANGE = {"disp": 0.005, "vel": 0.01, "acc": 0.1}
_UNIT = {"disp": "m", "vel": "m/s", "acc": "m/s2"}


def sensor_effects(channels: Mapping[str, tuple[str, int]] | Sequence[str]) -> tuple[ReleaseEffect, ...]:
    """Gain-and-lag and offset effects of each compared channel (name → (quantity, level))."""
    if not isinstance(channels, Mapping):
        channels = {c: ("acc", 0) for c in channels}
    P = EffectParameter
    out = []
    for c, (q, _) in channels.items():
        out.append(ReleaseEffect(
            f"gain_lag:{c}", "sensor.gain_lag",
            f"channel {c} reads g times the motion, tau late (calibration error and time lag)",
            (P("gain", "-", 0.7, 1.4, 1.0, f"gain of {c}"), P("lag_s", "s", -0.03, 0.03, 0.0, f"time lag of {c}")),
            sense=_gain_lag(c), channel=c))
        r = _OFFSET_RANGE[q]
        out.append(ReleaseEffect(
            f"offset:{c}", "sensor.offset", f"channel {c} reads the motion plus a constant offset",
            (P("offset", _UNIT[q], -r, r, 0.0, f"offset of {c}"),), sense=_offset(c), channel=c))
    return tuple(out)


def release_library(channels: Mapping[str, tuple[str, int]], n_floors: int = 3, push_m: float = 0.1
                    ) -> tuple[ReleaseEffect, ...]:
    """Every candidate: the model effects (:func:`model_effects` of ``n_floors`` and ``push_m`` [m]),
    the refinement of stage 2's first-mode damping and the sensor effects of the compared ``channels``."""
    return model_effects(n_floors, push_m) + (superstructure_damping(),) + sensor_effects(channels)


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
