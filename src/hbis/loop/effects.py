"""The library of candidate device effects: frozen descriptions with physical parameters.

An :class:`Effect` is a model extension: a name, what it means physically, its parameters with
units, bounds and *null value* (the value at which the effect is absent, the start of a probe),
the *signature* it leaves in the residual of a model that lacks it, its ``family`` (a key of
:data:`hbis.loop.core.FAMILIES`, the shared vocabulary of the release and device loops), and the
hysteretic ``core`` it sets, if any (the element, Bouc–Wen, LuGre and Dahl cores replace the
Coulomb slider; a model has one core). A :class:`DeviceModel` is the base Coulomb slider plus a
tuple of effects; its ``simulate`` is :func:`hbis.loop.device_models.device_force`.

The cores are *nested* in the Coulomb slider: at its null value (the stiffest transition in its
bounds) the element, Dahl and LuGre cores are the slider to within 1e-8 of the peak stroke, so
that a probe of a core starts at the Coulomb fit; Bouc–Wen only to 0.3 % (``_BW_STIFF``). The backlash (``gap_m``, null 0) composes with the element, Bouc–Wen and Dahl
cores, the LuGre core, and the Coulomb slider (then a rigid element core).

Bounds are stated as multiples of the scales of the data the model is fitted to
(:class:`DataScales`: peak force, peak stroke, peak velocity, time step), so the library carries
no constant fitted to one dataset and works on a device it has never seen.

The building-level loop on release tests uses the same :class:`Effect` description with its own
simulate function; nothing here depends on the device beyond ``simulate``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from hbis.errors import ConfigError
from hbis.loop import core as loop_core
from hbis.loop.device_models import BACKLASH_STATE, DeviceInput, core_of, device_force

__all__ = [
    "STATE_PARAMETERS",
    "DataScales",
    "EffectParameter",
    "Effect",
    "DeviceModel",
    "BASE_COULOMB",
    "DEVICE_EFFECTS",
    "measured_input_effect",
    "device_library",
]

#: Initial-state parameters of one record (not of the device): the element core's initial
#: slider position ``p0_m`` [m] (0: unloaded, backlash centred on u = 0), the smooth cores'
#: normalised hysteretic variable ``z0`` in [−1, 1] (0: unloaded), and the engagement coordinate
#: ``s0`` in [−2, 2] of a Bouc–Wen or Dahl core behind a backlash
#: (:func:`hbis.loop.device_models.backlash_state`).
STATE_PARAMETERS = ("p0_m", "z0", "s0")

_SCALES = ("force", "stroke", "velocity", "stiffness", "damping", "dt", "1")


@dataclass(frozen=True)
class DataScales:
    """Scales of the data an effect's bounds refer to.

    Attributes
    ----------
    force_kN, stroke_m, velocity_m_per_s : float
        Peak |force|, peak |stroke|, peak |velocity| over the fitted records.
    dt_s : float
        Time step [s].
    """

    force_kN: float
    stroke_m: float
    velocity_m_per_s: float
    dt_s: float

    def __post_init__(self) -> None:
        for name in ("force_kN", "stroke_m", "velocity_m_per_s", "dt_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"DataScales: {name} must be > 0, got {value}")

    def value(self, scale: str) -> float:
        """Size of ``scale`` (one of 'force', 'stroke', 'velocity', 'stiffness', 'damping', 'dt', '1')."""
        return {
            "force": self.force_kN,
            "stroke": self.stroke_m,
            "velocity": self.velocity_m_per_s,
            "stiffness": self.force_kN / self.stroke_m,
            "damping": self.force_kN / self.velocity_m_per_s,
            "dt": self.dt_s,
            "1": 1.0,
        }[scale]

    @classmethod
    def of(cls, inputs: Sequence[DeviceInput], forces: Sequence[np.ndarray]) -> "DataScales":
        """Scales of a set of records (inputs with their measured forces)."""
        return cls(
            force_kN=max(float(np.max(np.abs(f))) for f in forces),
            stroke_m=max(float(np.max(np.abs(i.u))) for i in inputs),
            velocity_m_per_s=max(float(np.max(np.abs(np.gradient(i.u, i.dt)))) for i in inputs),
            dt_s=min(i.dt for i in inputs),
        )


@dataclass(frozen=True)
class EffectParameter:
    """One physical parameter of an effect.

    Attributes
    ----------
    name : str
        Key in the parameter mapping of :func:`device_force`, unit in the name.
    unit : str
    meaning : str
    lower, upper, start : float
        Bounds and start value of a full fit as multiples of ``scale``.
    scale : str
        Which :class:`DataScales` size the numbers multiply.
    log : bool
        Search in log coordinates (range over decades; needs lower > 0).
    null : float or None
        Value (multiple of ``scale``) at which the effect is absent, the start of a probe; None
        for a parameter that has no effect at the others' null values (e.g. a shape exponent).
    """

    name: str
    unit: str
    meaning: str
    lower: float
    upper: float
    start: float
    scale: str = "1"
    log: bool = False
    null: float | None = None

    def __post_init__(self) -> None:
        if self.scale not in _SCALES:
            raise ConfigError(f"parameter {self.name!r}: unknown scale {self.scale!r} (one of {_SCALES})")
        if not self.lower <= self.start <= self.upper or not self.lower < self.upper:
            raise ConfigError(f"parameter {self.name!r}: need lower <= start <= upper, got "
                              f"{self.lower}, {self.start}, {self.upper}")
        if self.log and not self.lower > 0:
            raise ConfigError(f"parameter {self.name!r}: log-scaled needs lower > 0, got {self.lower}")
        if self.null is not None and not self.lower <= self.null <= self.upper:
            raise ConfigError(f"parameter {self.name!r}: null value {self.null} outside [{self.lower}, {self.upper}]")

    def bounds(self, scales: DataScales) -> tuple[float, float, float]:
        """(lower, upper, start) in the parameter's unit for data of these scales."""
        s = scales.value(self.scale)
        return self.lower * s, self.upper * s, self.start * s

    def physical(self, scales: DataScales) -> loop_core.EffectParameter:
        """The parameter in the shared vocabulary (:class:`hbis.loop.core.EffectParameter`), in its unit."""
        lo, hi, _ = self.bounds(scales)
        s = scales.value(self.scale)
        return loop_core.EffectParameter(self.name, self.unit, lo, hi, None if self.null is None else self.null * s,
                                         self.meaning, self.log)

    def probe_start(self, scales: DataScales) -> float:
        """Start of a probe [unit]: the null value, else the start value of a full fit."""
        return (self.start if self.null is None else self.null) * scales.value(self.scale)


@dataclass(frozen=True)
class Effect:
    """A candidate model extension.

    Attributes
    ----------
    name : str
    description : str
        The physics, one sentence.
    parameters : tuple of EffectParameter
    signature : str
        What a model lacking the effect leaves in its residual (the diagnostic to look at).
    family : str
        Its family, a key of :data:`hbis.loop.core.FAMILIES`.
    core : str or None
        Hysteretic core the effect sets ('elements', 'bouc_wen', 'lugre', 'dahl'), None for
        effects that add to any core.
    uses_measured_input : bool
        True if the effect reads a measured channel besides the stroke; such models are
        reported apart from the stroke-only ones.
    also : tuple of str
        Other families whose mechanism this form is as well (:class:`hbis.loop.core.Ambiguity`);
        none in the device library.
    """

    name: str
    description: str
    parameters: tuple[EffectParameter, ...]
    signature: str
    family: str = "friction.presliding"
    core: str | None = None
    uses_measured_input: bool = False
    also: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for family in (self.family, *self.also):
            if family not in loop_core.FAMILIES:
                raise ConfigError(f"effect {self.name!r}: family {family!r} is not in hbis.loop.core.FAMILIES")

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    def as_dict(self, scales: DataScales | None = None, values: Mapping[str, float] | None = None) -> dict:
        """JSON form: name, family, description, signature and the parameters (physical units with
        ``scales``, fitted value with ``values``)."""
        params = {}
        for p in self.parameters:
            if values is not None and p.name not in values:
                continue
            v = None if values is None else float(values[p.name])
            if scales is not None:
                params[p.name] = p.physical(scales).as_dict(v)
            else:
                params[p.name] = {**({"value": v} if v is not None else {}), "unit": p.unit, "meaning": p.meaning}
        return {"name": self.name, "family": self.family, "description": self.description,
                "signature": self.signature, "uses_measured_input": self.uses_measured_input, "parameters": params}


BASE_COULOMB = Effect(
    name="coulomb",
    description="Coulomb slider with direction-dependent slip force (rigid-plastic, exact stick)",
    parameters=(
        EffectParameter("F_pos_kN", "kN", "slip force while the stroke grows", 0.01, 2.0, 0.5, "force"),
        EffectParameter("F_neg_kN", "kN", "slip force while the stroke shrinks", 0.01, 2.0, 0.5, "force"),
    ),
    signature="residual is the whole force minus a square wave in the velocity sign",
    family="friction.velocity",
)

#: Smallest transition stroke of the element core, as a fraction of the peak stroke: its null
#: value (far below the stroke resolution of measured records and the smallest reversal of
#: smooth synthetic strokes: the rigid slider).
_RIGID = 1e-8
#: Largest stiffness of the Dahl and LuGre cores, in units of peak force / peak stroke: their null
#: value (transition F/σ ≈ 1e-8 of the peak stroke; both integrate exactly at any stiffness).
_STIFFEST = 1e8
#: Smallest Bouc–Wen yield stroke, as a fraction of the peak stroke: its null value. Not rigid:
#: the RK4 sub-steps (≤ 0.05 u_y) would make a smaller u_y slow, so a Bouc–Wen probe on a rigid
#: slider may end above it (reported as an optimiser failure, never ranked).
_BW_STIFF = 0.003


def _transition() -> EffectParameter:
    return EffectParameter("transition_m", "m", "stroke from a reversal to full slip the other way",
                           _RIGID, 2.0, 0.05, "stroke", True, null=_RIGID)


DEVICE_EFFECTS: tuple[Effect, ...] = (
    Effect(
        "viscous",
        "viscous damping: force proportional to the stroke velocity",
        (EffectParameter("c_kNs_per_m", "kN s/m", "viscous coefficient", 0.0, 1.0, 0.05, "damping", null=0.0),),
        "residual grows linearly with velocity, same sign",
        family="friction.velocity",
    ),
    Effect(
        "stribeck",
        "velocity-dependent friction: the slip force changes by ΔF at low speed and decays over v_s",
        (EffectParameter("stribeck_dF_kN", "kN", "low-speed excess of the slip force", -0.5, 0.5, 0.05, "force",
                         null=0.0),
         EffectParameter("stribeck_vs_m_per_s", "m/s", "Stribeck velocity", 0.005, 1.0, 0.1, "velocity", True)),
        "residual of the velocity sign, largest at low |v| and decaying with |v|",
        family="friction.velocity",
    ),
    Effect(
        "presliding_stiffness",
        "finite stiffness before slip: after a reversal the force crosses between the slip levels "
        "over a transition stroke δ instead of jumping (elastic–perfectly plastic slider)",
        (_transition(),),
        "residual of opposite sign right after each reversal, decaying with the distance travelled",
        family="friction.presliding", core="elements",
    ),
    Effect(
        "distributed_slip",
        "smooth rate-independent transition: several parallel elasto-plastic elements (Iwan/Masing) "
        "slipping one after another over the transition stroke δ, weight exponent q",
        (_transition(),
         EffectParameter("shape_q", "-", "weight exponent of the elements (q > 0: stiffness late)",
                         -1.0, 4.0, 0.0)),
        "residual against the distance since reversal with a smooth (not linear-then-flat) shape",
        family="friction.presliding", core="elements",
    ),
    Effect(
        "backlash",
        "backlash: a dead zone of total width 2g in the linkage, in which no force is transmitted, "
        "in series with the core (a rigid slider, the elements, Bouc–Wen, LuGre or Dahl)",
        (EffectParameter("gap_m", "m", "half-width g of the dead zone", 0.0, 0.5, 0.02, "stroke", null=0.0),),
        "after each reversal the measured force sits near zero over a stroke 2g before it rises",
        family="friction.backlash",
    ),
    Effect(
        "breakaway",
        "static versus kinetic friction: a stuck slider holds r times the kinetic force, then drops",
        (_transition(),
         EffectParameter("breakaway_ratio", "-", "static-to-kinetic friction ratio", 1.0, 3.0, 1.2, null=1.0)),
        "force overshoot at the start of slip after each stop or reversal",
        family="friction.breakaway", core="elements",
    ),
    Effect(
        "bouc_wen",
        "Bouc–Wen smooth hysteresis in place of the slider (yield stroke u_y, sharpness n, β)",
        (EffectParameter("bw_uy_m", "m", "yield stroke", _BW_STIFF, 1.0, 0.02, "stroke", True, null=_BW_STIFF),
         EffectParameter("bw_n", "-", "sharpness of the transition", 0.3, 6.0, 1.0),
         EffectParameter("bw_beta", "-", "unloading shape β (0.5: linear unloading)", 0.0, 1.0, 0.5)),
        "smooth transition after reversals; see presliding_stiffness",
        family="friction.presliding", core="bouc_wen",
    ),
    Effect(
        "lugre",
        "LuGre dynamic friction (bristle stiffness σ0, damping σ1, static ratio r, Stribeck v_s)",
        (EffectParameter("lugre_sigma0_kN_per_m", "kN/m", "bristle stiffness", 0.5, _STIFFEST, 20.0,
                         "stiffness", True, null=_STIFFEST),
         EffectParameter("lugre_sigma1_kNs_per_m", "kN s/m", "bristle damping", 0.0, 0.5, 0.0, "damping", null=0.0),
         EffectParameter("lugre_fs_ratio", "-", "static-to-Coulomb ratio", 1.0, 3.0, 1.0, null=1.0),
         EffectParameter("lugre_vs_m_per_s", "m/s", "Stribeck velocity", 0.005, 1.0, 0.1, "velocity", True)),
        "rate-dependent transition after reversals",
        family="friction.presliding", core="lugre",
    ),
    Effect(
        "dahl",
        "Dahl friction: rate-independent exponential approach to the slip force (σ, α)",
        (EffectParameter("dahl_sigma_kN_per_m", "kN/m", "initial stiffness", 0.5, _STIFFEST, 20.0, "stiffness",
                         True, null=_STIFFEST),
         EffectParameter("dahl_alpha", "-", "shape exponent", 0.2, 4.0, 1.0)),
        "smooth transition after reversals",
        family="friction.presliding", core="dahl",
    ),
    Effect(
        "parallel_spring",
        "a spring in parallel (position-dependent force, e.g. a centring or self-energising term)",
        (EffectParameter("k_par_kN_per_m", "kN/m", "parallel stiffness", -1.0, 1.0, 0.05, "stiffness", null=0.0),),
        "residual linear in the stroke",
        family="device.stiffness",
    ),
    Effect(
        "force_offset",
        "load-cell offset (sensor zero error)",
        (EffectParameter("offset_kN", "kN", "force offset", -0.5, 0.5, 0.0, "force", null=0.0),),
        "residual with a non-zero mean",
        family="sensor.offset",
    ),
    Effect(
        "sensor_lag",
        "time lag between the force and the stroke channels",
        (EffectParameter("lag_s", "s", "force lag behind the stroke", 0.0, 100.0, 2.0, "dt", null=0.0),),
        "residual spikes at each force jump, proportional to the force rate",
        family="sensor.gain_lag",
    ),
)


def measured_input_effect(channels: Sequence[str]) -> Effect:
    """Effect adding ``Σ b_j a_j(t)`` of measured input channels ``a_j`` [kN] to the force.

    For a band brake the actuator forces read the band tension, which is nearly the friction
    force itself: a model with this effect *uses measured inputs* and is reported apart.
    """
    if not channels:
        raise ConfigError("measured_input_effect: no channel given")
    return Effect(
        "measured_inputs",
        "force proportional to measured input channel(s) " + ", ".join(channels),
        tuple(EffectParameter(f"gain_{c}", "-", f"gain on measured channel {c!r}", -5.0, 5.0, 0.0, null=0.0)
              for c in channels),
        "residual correlated with the measured channel(s)",
        family="input.measured", uses_measured_input=True,
    )


def device_library(aux_channels: Sequence[str] = ()) -> tuple[Effect, ...]:
    """The device candidates, plus the measured-input effect if auxiliary channels are given."""
    return DEVICE_EFFECTS + ((measured_input_effect(aux_channels),) if aux_channels else ())


@dataclass(frozen=True)
class DeviceModel:
    """Base Coulomb slider plus effects, simulated in device-test mode.

    Attributes
    ----------
    effects : tuple of Effect
        Added effects, in the order the loop accepted them (the base is not listed).
    base : Effect
    rigid_transition_m : float, optional
        Transition [m] of an element core without ``transition_m`` (a backlash on the Coulomb
        slider): the null value of ``transition_m`` for the data's scales
        (:meth:`for_scales`), so that adding a transition starts from this model exactly.
    """

    effects: tuple[Effect, ...] = ()
    base: Effect = BASE_COULOMB
    simulate_fn: Callable[[Mapping[str, np.ndarray], DeviceInput], np.ndarray] = field(
        default=device_force, repr=False, compare=False)
    rigid_transition_m: float | None = field(default=None, compare=False)

    @property
    def parameters(self) -> tuple[EffectParameter, ...]:
        """Parameters of base and effects, each once (effects may share one, e.g. transition_m)."""
        seen, out = set(), []
        for e in (self.base,) + self.effects:
            for p in e.parameters:
                if p.name not in seen:
                    seen.add(p.name)
                    out.append(p)
        return tuple(out)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    @property
    def uses_measured_input(self) -> bool:
        return any(e.uses_measured_input for e in self.effects)

    @property
    def core(self) -> str | None:
        """The hysteretic core its effects set (None: the Coulomb slider)."""
        cores = {e.core for e in self.effects if e.core}
        return cores.pop() if cores else None

    def has(self, effect: Effect) -> bool:
        return any(e.name == effect.name for e in self.effects)

    def accepts(self, effect: Effect) -> bool:
        """Whether ``effect`` nests in this model: not in it yet, and of its core (or of none when
        the model has none)."""
        if self.has(effect) or effect.uses_measured_input and self.uses_measured_input:
            return False
        return effect.core is None or self.core in (None, effect.core)

    def with_effect(self, effect: Effect) -> "DeviceModel":
        """This model plus ``effect``; effects of another core are dropped (core replaced)."""
        keep = tuple(e for e in self.effects if effect.core is None or e.core in (None, effect.core))
        return DeviceModel(keep + (effect,), self.base, self.simulate_fn, self.rigid_transition_m)

    def for_scales(self, scales: DataScales) -> "DeviceModel":
        """This model with the rigid transition of data of these scales (the null of ``transition_m``)."""
        return replace(self, rigid_transition_m=_RIGID * scales.stroke_m)

    @property
    def state_parameter(self) -> str | None:
        """Name of the core's initial-state parameter (of :data:`STATE_PARAMETERS`), None for Coulomb."""
        core = core_of(self.names)
        if core == "coulomb":
            return None
        if core == "elements":
            return "p0_m"
        return BACKLASH_STATE if "gap_m" in self.names else "z0"

    def simulate(self, x: Mapping[str, np.ndarray], inp: DeviceInput) -> np.ndarray:
        """Force [kN], shape (n_c, n), for parameter rows ``x[name]`` of shape (n_c,).

        Entries of :data:`STATE_PARAMETERS` in ``x`` (the initial internal state of one record)
        are passed on; other entries not of this model are ignored.
        """
        missing = [n for n in self.names if n not in x]
        if missing:
            raise ConfigError(f"DeviceModel.simulate: parameters {missing} missing")
        keep = self.names + tuple(n for n in STATE_PARAMETERS if n in x)
        xs = {n: x[n] for n in keep}
        if self.rigid_transition_m is not None and "transition_m" not in xs and core_of(xs) == "elements":
            xs["transition_m"] = np.full(np.shape(x[self.names[0]]), self.rigid_transition_m)
        return self.simulate_fn(xs, inp)

    def label(self) -> str:
        return "+".join((self.base.name,) + tuple(e.name for e in self.effects))
