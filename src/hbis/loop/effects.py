"""The library of candidate device effects: frozen descriptions with physical parameters.

An :class:`Effect` is a model extension: a name, what it means physically, its parameters with
units and bounds, the *signature* it leaves in the residual of a model that lacks it, and the
family of hysteretic core it belongs to (effects of different core families replace each other's
core instead of adding to it). A :class:`DeviceModel` is the base Coulomb slider plus a tuple of
effects; its ``simulate`` is :func:`hbis.loop.device_models.device_force`.

Bounds are stated as multiples of the scales of the data the model is fitted to
(:class:`DataScales`: peak force, peak stroke, peak velocity, time step), so the library carries
no constant fitted to one dataset and works on a device it has never seen.

The building-level loop on release tests uses the same :class:`Effect` description with its own
simulate function; nothing here depends on the device beyond ``simulate``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from hbis.errors import ConfigError
from hbis.loop.device_models import DeviceInput, device_force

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
#: slider position ``p0_m`` [m] (0: unloaded, backlash centred on u = 0) and the smooth cores'
#: normalised hysteretic variable ``z0`` in [−1, 1] (0: unloaded).
STATE_PARAMETERS = ("p0_m", "z0")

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
        Bounds and start value as multiples of ``scale``.
    scale : str
        Which :class:`DataScales` size the three numbers multiply.
    log : bool
        Search in log coordinates (range over decades; needs lower > 0).
    """

    name: str
    unit: str
    meaning: str
    lower: float
    upper: float
    start: float
    scale: str = "1"
    log: bool = False

    def __post_init__(self) -> None:
        if self.scale not in _SCALES:
            raise ConfigError(f"parameter {self.name!r}: unknown scale {self.scale!r} (one of {_SCALES})")
        if not self.lower <= self.start <= self.upper or not self.lower < self.upper:
            raise ConfigError(f"parameter {self.name!r}: need lower <= start <= upper, got "
                              f"{self.lower}, {self.start}, {self.upper}")
        if self.log and not self.lower > 0:
            raise ConfigError(f"parameter {self.name!r}: log-scaled needs lower > 0, got {self.lower}")

    def bounds(self, scales: DataScales) -> tuple[float, float, float]:
        """(lower, upper, start) in the parameter's unit for data of these scales."""
        s = scales.value(self.scale)
        return self.lower * s, self.upper * s, self.start * s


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
    family : str or None
        Hysteretic core the effect belongs to ('elements', 'bouc_wen', 'lugre', 'dahl'); effects
        of another core family are dropped when this one is added. None for additive terms.
    uses_measured_input : bool
        True if the effect reads a measured channel besides the stroke; such models are
        reported apart from the stroke-only ones.
    """

    name: str
    description: str
    parameters: tuple[EffectParameter, ...]
    signature: str
    family: str | None = None
    uses_measured_input: bool = False

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)


BASE_COULOMB = Effect(
    name="coulomb",
    description="Coulomb slider with direction-dependent slip force (rigid-plastic, exact stick)",
    parameters=(
        EffectParameter("F_pos_kN", "kN", "slip force while the stroke grows", 0.01, 2.0, 0.5, "force"),
        EffectParameter("F_neg_kN", "kN", "slip force while the stroke shrinks", 0.01, 2.0, 0.5, "force"),
    ),
    signature="residual is the whole force minus a square wave in the velocity sign",
)

_ELEMENT_CORE = "elements"

DEVICE_EFFECTS: tuple[Effect, ...] = (
    Effect(
        "viscous",
        "viscous damping: force proportional to the stroke velocity",
        (EffectParameter("c_kNs_per_m", "kN s/m", "viscous coefficient", 0.0, 1.0, 0.05, "damping"),),
        "residual grows linearly with velocity, same sign",
    ),
    Effect(
        "stribeck",
        "velocity-dependent friction: the slip force changes by ΔF at low speed and decays over v_s",
        (EffectParameter("stribeck_dF_kN", "kN", "low-speed excess of the slip force", -0.5, 0.5, 0.05, "force"),
         EffectParameter("stribeck_vs_m_per_s", "m/s", "Stribeck velocity", 0.005, 1.0, 0.1, "velocity", True)),
        "residual of the velocity sign, largest at low |v| and decaying with |v|",
    ),
    Effect(
        "presliding_stiffness",
        "finite stiffness before slip: after a reversal the force crosses between the slip levels "
        "over a transition stroke δ instead of jumping (elastic–perfectly plastic slider)",
        (EffectParameter("transition_m", "m", "stroke from a reversal to full slip the other way",
                         0.001, 2.0, 0.05, "stroke", True),),
        "residual of opposite sign right after each reversal, decaying with the distance travelled",
        family=_ELEMENT_CORE,
    ),
    Effect(
        "distributed_slip",
        "smooth rate-independent transition: several parallel elasto-plastic elements (Iwan/Masing) "
        "slipping one after another over the transition stroke δ, weight exponent q",
        (EffectParameter("transition_m", "m", "stroke from a reversal to full slip the other way",
                         0.001, 2.0, 0.05, "stroke", True),
         EffectParameter("shape_q", "-", "weight exponent of the elements (q > 0: stiffness late)",
                         -1.0, 4.0, 0.0)),
        "residual against the distance since reversal with a smooth (not linear-then-flat) shape",
        family=_ELEMENT_CORE,
    ),
    Effect(
        "backlash",
        "backlash: a dead zone of total width 2g in the linkage, in which no force is transmitted, "
        "in series with the elastic slider (transition stroke δ)",
        (EffectParameter("transition_m", "m", "stroke from a reversal to full slip the other way",
                         0.001, 2.0, 0.05, "stroke", True),
         EffectParameter("gap_m", "m", "half-width g of the dead zone", 0.0, 0.5, 0.02, "stroke")),
        "after each reversal the measured force sits near zero over a stroke 2g before it rises",
        family=_ELEMENT_CORE,
    ),
    Effect(
        "breakaway",
        "static versus kinetic friction: a stuck slider holds r times the kinetic force, then drops",
        (EffectParameter("transition_m", "m", "stroke from a reversal to full slip the other way",
                         0.001, 2.0, 0.05, "stroke", True),
         EffectParameter("breakaway_ratio", "-", "static-to-kinetic friction ratio", 1.0, 3.0, 1.2)),
        "force overshoot at the start of slip after each stop or reversal",
        family=_ELEMENT_CORE,
    ),
    Effect(
        "bouc_wen",
        "Bouc–Wen smooth hysteresis in place of the slider (yield stroke u_y, sharpness n, β)",
        (EffectParameter("bw_uy_m", "m", "yield stroke", 0.001, 1.0, 0.02, "stroke", True),
         EffectParameter("bw_n", "-", "sharpness of the transition", 0.3, 6.0, 1.0),
         EffectParameter("bw_beta", "-", "unloading shape β (0.5: linear unloading)", 0.0, 1.0, 0.5)),
        "smooth transition after reversals; see presliding_stiffness",
        family="bouc_wen",
    ),
    Effect(
        "lugre",
        "LuGre dynamic friction (bristle stiffness σ0, damping σ1, static ratio r, Stribeck v_s)",
        (EffectParameter("lugre_sigma0_kN_per_m", "kN/m", "bristle stiffness", 0.5, 2000.0, 20.0,
                         "stiffness", True),
         EffectParameter("lugre_sigma1_kNs_per_m", "kN s/m", "bristle damping", 0.0, 0.5, 0.0, "damping"),
         EffectParameter("lugre_fs_ratio", "-", "static-to-Coulomb ratio", 1.0, 3.0, 1.0),
         EffectParameter("lugre_vs_m_per_s", "m/s", "Stribeck velocity", 0.005, 1.0, 0.1, "velocity", True)),
        "rate-dependent transition after reversals",
        family="lugre",
    ),
    Effect(
        "dahl",
        "Dahl friction: rate-independent exponential approach to the slip force (σ, α)",
        (EffectParameter("dahl_sigma_kN_per_m", "kN/m", "initial stiffness", 0.5, 2000.0, 20.0, "stiffness", True),
         EffectParameter("dahl_alpha", "-", "shape exponent", 0.2, 4.0, 1.0)),
        "smooth transition after reversals",
        family="dahl",
    ),
    Effect(
        "parallel_spring",
        "a spring in parallel (position-dependent force, e.g. a centring or self-energising term)",
        (EffectParameter("k_par_kN_per_m", "kN/m", "parallel stiffness", -1.0, 1.0, 0.05, "stiffness"),),
        "residual linear in the stroke",
    ),
    Effect(
        "force_offset",
        "load-cell offset (sensor zero error)",
        (EffectParameter("offset_kN", "kN", "force offset", -0.5, 0.5, 0.0, "force"),),
        "residual with a non-zero mean",
    ),
    Effect(
        "sensor_lag",
        "time lag between the force and the stroke channels",
        (EffectParameter("lag_s", "s", "force lag behind the stroke", 0.0, 100.0, 2.0, "dt"),),
        "residual spikes at each force jump, proportional to the force rate",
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
        tuple(EffectParameter(f"gain_{c}", "-", f"gain on measured channel {c!r}", -5.0, 5.0, 0.0)
              for c in channels),
        "residual correlated with the measured channel(s)",
        uses_measured_input=True,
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
    """

    effects: tuple[Effect, ...] = ()
    base: Effect = BASE_COULOMB
    simulate_fn: Callable[[Mapping[str, np.ndarray], DeviceInput], np.ndarray] = field(
        default=device_force, repr=False, compare=False)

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
    def family(self) -> str | None:
        fams = {e.family for e in self.effects if e.family}
        return fams.pop() if fams else None

    def has(self, effect: Effect) -> bool:
        return any(e.name == effect.name for e in self.effects)

    def contains_all_parameters_of(self, effect: Effect) -> bool:
        return set(effect.parameter_names) <= set(self.names)

    def with_effect(self, effect: Effect) -> "DeviceModel":
        """This model plus ``effect``; effects of another core family are dropped (core replaced)."""
        keep = tuple(e for e in self.effects
                     if effect.family is None or e.family in (None, effect.family))
        return DeviceModel(keep + (effect,), self.base, self.simulate_fn)

    @property
    def state_parameter(self) -> str | None:
        """Name of the core's initial-state parameter (of :data:`STATE_PARAMETERS`), None for Coulomb."""
        family = self.family
        return None if family is None else "p0_m" if family == "elements" else "z0"

    def simulate(self, x: Mapping[str, np.ndarray], inp: DeviceInput) -> np.ndarray:
        """Force [kN], shape (n_c, n), for parameter rows ``x[name]`` of shape (n_c,).

        Entries of :data:`STATE_PARAMETERS` in ``x`` (the initial internal state of one record)
        are passed on; other entries not of this model are ignored.
        """
        missing = [n for n in self.names if n not in x]
        if missing:
            raise ConfigError(f"DeviceModel.simulate: parameters {missing} missing")
        keep = self.names + tuple(n for n in STATE_PARAMETERS if n in x)
        return self.simulate_fn({n: x[n] for n in keep}, inp)

    def label(self) -> str:
        return "+".join((self.base.name,) + tuple(e.name for e in self.effects))
