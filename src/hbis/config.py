"""TOML configuration → frozen model, load, time and solver descriptions; and back to TOML.

This module parses (:func:`load_config`, :func:`parse_config`) and writes (:func:`config_toml`),
nothing more: it imports neither the engine nor a solver, and runs nothing.  The ``[load]``
table gives a model-layer load (:mod:`hbis.model.loads`); :func:`hbis.simulate` runs a
:class:`Config`.

Schema (units in the key names; every key not listed here is an error)::

    [model]
    base_mass_t = 797.5                 # base slab mass, t
    story_heights_m = [4.25, 3.0, 3.0]  # optional, for drifts

    [model.superstructure]              # either modal data ...
    masses_t = [733.3, 589.5, 279.6]
    frequencies_hz = [4.1, 12.8, 19.9]
    damping_ratios = [0.0352, 0.0697, 0.028]
    mode_shapes = [[0.452, -0.713, 0.638],  # rows = floors (bottom first),
                   [0.812, -0.090, -1.026], # columns = modes
                   [1.0, 1.0, 1.0]]
    # ... or explicit matrices on the floor displacements relative to the base:
    # stiffness_kN_per_m = [[...]], damping_kNs_per_m = [[...]]
    mass_scale = 1.0                    # optional λ on masses, K and C (Sec 4.7.1)

    [[model.bearings]]                  # bilinear rubber bearings (per bearing)
    k0_kN_per_m = 2116.0
    k1_kN_per_m = 600.0
    Q_kN = 40.2
    count = 16
    dof = 0                             # optional, default 0 (base)

    [[model.sliders]]                   # Coulomb slider groups
    mu_percent = 1.13                   # or mu = 0.0113; or a velocity-dependent law:
    axial_load_kN = 750.0               #   mu_min, mu_max, v_ref_mps [, mu_static]
    count = 4                           #   mu(v) = mu_max - (mu_max - mu_min) exp(-|v|/v_ref)

    [[model.dampers]]                   # linear viscous dampers
    c_kNs_per_m = 100.0
    count = 1

    [[model.stiffening]]                # large-strain stiffening springs beside the bearings
    k_kN_per_m = 300.0                  #   F = count k u_s sign(u) max(|u|/u_s - 1, 0)^exponent
    u_s_m = 0.25                        #   onset displacement
    exponent = 2.0                      #   optional, default 1 (trilinear backbone)
    count = 16

    [load]
    kind = "release"                    # "release" | "ground_motion"
    u0_m = 0.1011                       # release: push displacement
    ramp_s = 0.02                       # release: duration of the load release
    # ground_motion: record = "path/to/record.AT2" (relative to this file), scale = 1.0

    [time]
    dt_s = 0.001
    duration_s = 6.0                    # ground motion: default = record length

    [[sensors]]                         # optional: how a channel reads the motion
    channel = "3FL-X"                   # record channel, or u_b / v_b (base disp., vel.)
    gain = 1.0                          # reading = gain x(t - lag_s) + offset (SI units)
    lag_s = 0.0
    offset = 0.0

    [solver]
    name = "native"                     # see `hbis solvers`
    fallback = []                       # backends tried when a step fails
    [solver.options.osqp]               # per-backend options overriding hbis's
    eps_abs = 1e-10

Every number is checked where it is read (:func:`parse_config`): a TOML number, finite, inside
its range in :data:`RANGES`; the products the engine forms from them stay below
:data:`MAX_DERIVED`.  What depends on the run is checked when the config is simulated
(:func:`hbis.engine.simulate`): the step count ``duration / dt`` below :data:`MAX_STEPS` and the
memory available, with the values that will run (a ``--dt`` or ``--duration`` given on the
command line replaces the file's before the check), and the solver names (an unknown or
uninstalled backend is a :class:`ConfigError` naming the file and the key), so that reading a
config imports no backend; the simulation also refuses a result holding NaN or inf.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from hbis.model.loads import GroundAcceleration, Release
from hbis.errors import ConfigError, HbisError
from hbis.model.sensors import SensorEffect
from hbis.model import (BilinearBearing, Building, CoulombSliders, StiffeningSpring, Superstructure,
                        VelocityDependentSliders, ViscousDamper)

__all__ = ["Config", "MAX_STEPS", "RANGES", "SensorEffect", "check_steps", "config_toml", "load_config",
           "parse_config"]

#: Accepted range (low, high) of every numeric key, in the key's unit, both ends included
#: except where the key must be > 0 (a ``0.0`` low end marked by :data:`_POSITIVE`).  The ranges
#: are wide (far beyond any building) and exist so that a typo such as ``1e300`` is rejected
#: where it is read, not met later as an overflow inside the time loop.
RANGES: dict[str, tuple[float, float]] = {
    "base_mass_t": (1e-6, 1e9),
    "masses_t": (1e-6, 1e9),
    "frequencies_hz": (1e-6, 1e4),
    "damping_ratios": (0.0, 10.0),
    "mode_shapes": (-1e6, 1e6),
    "stiffness_kN_per_m": (-1e15, 1e15),
    "damping_kNs_per_m": (-1e15, 1e15),
    "mass_scale": (1e-6, 1e6),
    "story_heights_m": (1e-3, 1e3),
    "k0_kN_per_m": (1e-6, 1e12),
    "k1_kN_per_m": (1e-6, 1e12),
    "Q_kN": (0.0, 1e9),
    "mu": (0.0, 1.0),
    "mu_percent": (0.0, 100.0),
    "axial_load_kN": (0.0, 1e9),
    "c_kNs_per_m": (0.0, 1e12),
    "k_kN_per_m": (0.0, 1e12),
    "u_s_m": (1e-6, 100.0),
    "exponent": (1.0, 4.0),
    "count": (1, 1_000_000),
    "dof": (0, 1_000),
    "u0_m": (-100.0, 100.0),
    "ramp_s": (0.0, 1e4),
    "scale": (-1e6, 1e6),
    "dt_s": (1e-9, 10.0),
    "duration_s": (1e-9, 1e7),
    "mu_min": (0.0, 1.0),
    "mu_max": (0.0, 1.0),
    "mu_static": (0.0, 1.0),
    "v_ref_mps": (1e-9, 1e3),
    "gain": (1e-6, 1e6),
    "lag_s": (-10.0, 10.0),
    "offset": (-1e6, 1e6),
}
#: Keys that must be strictly > 0 (their low end above is the smallest accepted value).
_POSITIVE = {"base_mass_t", "masses_t", "frequencies_hz", "mass_scale", "story_heights_m", "k0_kN_per_m",
             "k1_kN_per_m", "dt_s", "duration_s", "v_ref_mps", "gain", "u_s_m"}
#: Largest derived device quantity (count × k, count × μ·N, the bilinear F_y = count·Q·k0/(k0 − k1)),
#: kN or kN/m: beyond it the step matrices lose every digit.
MAX_DERIVED = 1e15
#: Largest number of time steps of a simulation (duration / dt); beyond it, or beyond the memory
#: the result would need, the run is refused before anything is allocated.
MAX_STEPS = 100_000_000


def _sensors(data: Mapping) -> tuple[SensorEffect, ...]:
    val = data.get("sensors", [])
    if not isinstance(val, list) or not all(isinstance(x, dict) for x in val):
        raise ConfigError("config: sensors must be an array of tables ([[sensors]])")
    out = []
    for i, t in enumerate(val):
        where = f"[[sensors]] #{i + 1}"
        _keys(t, {"channel", "gain", "lag_s", "offset"}, where)
        ch = t.get("channel")
        if not isinstance(ch, str) or not ch:
            raise ConfigError(f"{where}: channel must be a channel name")
        out.append(SensorEffect(ch, _value(t, "gain", where, 1.0), _value(t, "lag_s", where, 0.0),
                                _value(t, "offset", where, 0.0)))
    names = [x.channel for x in out]
    if len(set(names)) != len(names):
        raise ConfigError(f"config: a channel has two [[sensors]] tables: {names}")
    return tuple(out)


@dataclass(frozen=True)
class Config:
    """A parsed configuration: what to simulate, under what, and how.

    Attributes
    ----------
    building : Building
    load : Release or GroundAcceleration
        The ``[load]`` table as a model-layer load (:mod:`hbis.model.loads`).
    dt : float
        Time step, s.
    duration : float
        Simulated time, s.
    solver : str
        Backend name (checked when simulated).
    fallback : tuple of str
        Backends tried when a step fails (checked when simulated).
    options : mapping
        Per-backend option overrides.
    story_heights_m : tuple of float
        Story heights for drifts, m (empty if not given).
    path : Path or None
        File the config was read from.
    sensors : tuple of SensorEffect
        The ``[[sensors]]`` tables: how each named channel reads the motion (a model of the
        instrument, applied to simulated channels before they are compared with a record).
    """

    building: Building
    load: Any
    dt: float
    duration: float
    solver: str = "native"
    fallback: tuple[str, ...] = ()
    options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    story_heights_m: tuple[float, ...] = ()
    path: Path | None = None
    sensors: tuple[SensorEffect, ...] = ()


def _table(parent: Mapping, key: str, where: str, required=True) -> dict:
    if key not in parent:
        if required:
            raise ConfigError(f"{where}: missing table [{key}]")
        return {}
    val = parent[key]
    if not isinstance(val, dict):
        raise ConfigError(f"{where}.{key} must be a table, got {val!r}")
    return val


def _keys(table: Mapping, allowed: set[str], where: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(sorted(allowed))}")


def _get(table: Mapping, key: str, where: str, default=...):
    if key in table:
        return table[key]
    if default is ...:
        raise ConfigError(f"{where}: missing key {key!r}")
    return default


def _number(x, where: str, key: str | None = None) -> float:
    """``x`` as a finite float; with ``key`` also inside :data:`RANGES` [key]."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ConfigError(f"{where} must be a number, got {x!r}")
    try:
        v = float(x)
    except OverflowError:  # a TOML integer beyond the float range
        raise ConfigError(f"{where} is too large, got {x!r}") from None
    if not math.isfinite(v):
        raise ConfigError(f"{where} must be finite, got {x!r}")
    if key is not None:
        lo, hi = RANGES[key]
        if key in _POSITIVE and v <= 0.0:
            raise ConfigError(f"{where} must be > 0, got {x!r}")
        if v < lo:
            raise ConfigError(f"{where} must be >= {lo:g}, got {x!r}")
        if v > hi:
            raise ConfigError(f"{where} must be <= {hi:g}, got {x!r}")
    return v


def _value(table: Mapping, key: str, where: str, default=...) -> float:
    """The number ``table[key]`` (or ``default``), checked against :data:`RANGES` [key]."""
    return _number(_get(table, key, where, default), f"{where} {key}", key)


def _integer(table: Mapping, key: str, where: str, default: int) -> int:
    """The integer ``table[key]`` (or ``default``) inside :data:`RANGES` [key]."""
    x = table.get(key, default)
    lo, hi = RANGES[key]
    if isinstance(x, bool) or not isinstance(x, int) or not lo <= x <= hi:
        raise ConfigError(f"{where} {key} must be an integer from {lo} to {hi}, got {x!r}")
    return x


def _array(table: Mapping, key: str, where: str, ndim: int) -> np.ndarray:
    """The ``ndim``-dimensional array of numbers ``table[key]``, every entry inside :data:`RANGES` [key]."""
    x = _get(table, key, where)

    def walk(v, depth: int, index: str):
        if depth == ndim:
            return _number(v, f"{where} {key}{index}", key)
        if not isinstance(v, list) or not v:
            shape = "a non-empty array" if depth == 0 else "a non-empty array of arrays"
            raise ConfigError(f"{where} {key}{index} must be {shape} of numbers, got {v!r}")
        return [walk(e, depth + 1, f"{index}[{i}]") for i, e in enumerate(v)]

    rows = walk(x, 0, "")
    if ndim == 2 and len({len(r) for r in rows}) != 1:
        raise ConfigError(f"{where} {key}: rows of different lengths {[len(r) for r in rows]}")
    return np.array(rows, dtype=float)


def _derived(value: float, what: str, where: str) -> None:
    """Reject a product of config values (μ·N·count, count·k, F_y, ...) that leaves the float range."""
    if not (math.isfinite(value) and abs(value) <= MAX_DERIVED):
        raise ConfigError(f"{where}: {what} = {value:.3g} is beyond {MAX_DERIVED:g} (overflow)")


def _superstructure(t: Mapping) -> Superstructure:
    where = "[model.superstructure]"
    modal = {"masses_t", "frequencies_hz", "damping_ratios", "mode_shapes"}
    matrices = {"masses_t", "stiffness_kN_per_m", "damping_kNs_per_m"}
    _keys(t, modal | matrices | {"mass_scale"}, where)
    if "mode_shapes" in t or "frequencies_hz" in t:
        keys, ndims = ("masses_t", "frequencies_hz", "damping_ratios", "mode_shapes"), (1, 1, 1, 2)
    else:
        keys, ndims = ("masses_t", "stiffness_kN_per_m", "damping_kNs_per_m"), (1, 2, 2)
    arrays = [_array(t, k, where, nd) for k, nd in zip(keys, ndims)]
    n = arrays[0].size
    if any(a.shape != (n,) * a.ndim for a in arrays):
        shapes = ", ".join(f"{k} {'×'.join(map(str, a.shape))}" for k, a in zip(keys, arrays))
        raise ConfigError(f"{where}: one value (one row and column) per floor, got {shapes}")
    ss = (Superstructure.from_modal if len(keys) == 4 else Superstructure)(*arrays)
    if "mass_scale" in t:
        ss = ss.scaled(_value(t, "mass_scale", where))
    for name, A in (("stiffness", ss.K), ("damping", ss.C)):
        _derived(float(np.abs(A).max()), f"the largest {name} matrix entry", where)
    return ss


def _devices(model: Mapping) -> tuple[tuple, tuple, tuple, tuple]:
    def items(key):
        val = model.get(key, [])
        if not isinstance(val, list) or not all(isinstance(x, dict) for x in val):
            raise ConfigError(f"[model] {key} must be an array of tables ([[model.{key}]])")
        return val

    bearings = []
    for i, b in enumerate(items("bearings")):
        where = f"[[model.bearings]] #{i + 1}"
        _keys(b, {"k0_kN_per_m", "k1_kN_per_m", "Q_kN", "count", "dof"}, where)
        bearing = BilinearBearing(_value(b, "k0_kN_per_m", where), _value(b, "k1_kN_per_m", where),
                                  _value(b, "Q_kN", where), _integer(b, "count", where, 1),
                                  _integer(b, "dof", where, 0))
        _derived(bearing.k_e, "count × k0_kN_per_m", where)
        _derived(bearing.k_h, "count × k0·k1/(k0 − k1) (hardening spring)", where)
        _derived(bearing.F_y, "count × Q·k0/(k0 − k1) (yield force)", where)
        bearings.append(bearing)
    sliders = []
    for i, s in enumerate(items("sliders")):
        where = f"[[model.sliders]] #{i + 1}"
        _keys(s, {"mu", "mu_percent", "mu_min", "mu_max", "v_ref_mps", "mu_static", "axial_load_kN", "count",
                  "dof"}, where)
        law = {"mu_min", "mu_max", "v_ref_mps"} & set(s)
        if law:
            if law != {"mu_min", "mu_max", "v_ref_mps"} or "mu" in s or "mu_percent" in s:
                raise ConfigError(f"{where}: a velocity-dependent slider gives mu_min, mu_max and v_ref_mps "
                                  "(and optionally mu_static), and no mu or mu_percent")
            slider = VelocityDependentSliders(
                _value(s, "mu_min", where), _value(s, "mu_max", where), _value(s, "v_ref_mps", where),
                _value(s, "axial_load_kN", where), _integer(s, "count", where, 1), _integer(s, "dof", where, 0),
                _value(s, "mu_static", where) if "mu_static" in s else None)
            _derived(slider.F_f0, "max(mu_min, mu_max, mu_static) × axial_load_kN × count", where)
            sliders.append(slider)
            continue
        if "mu_static" in s:
            raise ConfigError(f"{where}: mu_static belongs to a velocity-dependent slider (mu_min, mu_max, v_ref_mps)")
        if ("mu" in s) == ("mu_percent" in s):
            raise ConfigError(f"{where}: give exactly one of 'mu' (fraction) or 'mu_percent'")
        mu = _value(s, "mu", where) if "mu" in s else _value(s, "mu_percent", where) / 100.0
        slider = CoulombSliders(mu, _value(s, "axial_load_kN", where), _integer(s, "count", where, 1),
                                _integer(s, "dof", where, 0))
        _derived(slider.F_f0, f"{'mu' if 'mu' in s else 'mu_percent/100'} × axial_load_kN × count", where)
        sliders.append(slider)
    dampers = []
    for i, d in enumerate(items("dampers")):
        where = f"[[model.dampers]] #{i + 1}"
        _keys(d, {"c_kNs_per_m", "count", "dof"}, where)
        damper = ViscousDamper(_value(d, "c_kNs_per_m", where), _integer(d, "count", where, 1),
                               _integer(d, "dof", where, 0))
        _derived(damper.c * damper.count, "c_kNs_per_m × count", where)
        dampers.append(damper)
    springs = []
    for i, t in enumerate(items("stiffening")):
        where = f"[[model.stiffening]] #{i + 1}"
        _keys(t, {"k_kN_per_m", "u_s_m", "exponent", "count", "dof"}, where)
        spring = StiffeningSpring(_value(t, "k_kN_per_m", where), _value(t, "u_s_m", where),
                                  _value(t, "exponent", where, 1.0), _integer(t, "count", where, 1),
                                  _integer(t, "dof", where, 0))
        _derived(spring.k * spring.count, "k_kN_per_m × count", where)
        springs.append(spring)
    return tuple(bearings), tuple(sliders), tuple(dampers), tuple(springs)


def _load(t: Mapping, base: Path | None):
    where = "[load]"
    kind = _get(t, "kind", where)
    if kind == "release":
        _keys(t, {"kind", "u0_m", "ramp_s"}, where)
        return Release(_value(t, "u0_m", where), _value(t, "ramp_s", where, 0.02))
    if kind == "ground_motion":
        _keys(t, {"kind", "record", "scale"}, where)
        from hbis.io.ground_motion import read_ground_motion

        record = _get(t, "record", where)
        if not isinstance(record, str) or not record:
            raise ConfigError(f"{where} record must be a file name, got {record!r}")
        path = Path(record)
        if base is not None and not path.is_absolute():
            path = base / path
        rec = read_ground_motion(path)
        return GroundAcceleration(rec.dt, rec.acc, _value(t, "scale", where, 1.0))
    raise ConfigError(f"{where} kind must be 'release' or 'ground_motion', got {kind!r}")


def _available_memory_bytes() -> int | None:
    """Memory the system can still give, bytes (``MemAvailable``), or None where unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_steps(dt: float, duration: float, building: Building | None = None, *,
                dt_name: str = "[time] dt_s", duration_name: str = "[time] duration_s") -> int:
    """Number of time steps ``round(duration/dt)``, refused when it cannot be run.

    Refused (:class:`ConfigError` naming both keys): a step or duration that is not a positive
    finite number of seconds, fewer than one step, more than :data:`MAX_STEPS`, or histories
    (about ``2·(5n + 4R + 3F + 12)`` floats per step for n DOFs, R rubber and F friction groups,
    the factor 2 for the copies written to a file) larger than the memory available.
    """
    for name, x in ((dt_name, dt), (duration_name, duration)):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not (math.isfinite(x) and x > 0):
            raise ConfigError(f"{name} must be a positive number of seconds, got {x!r}")
    steps = duration / dt
    if not math.isfinite(steps) or steps > MAX_STEPS:
        raise ConfigError(f"{duration_name} / {dt_name} = {duration!r} / {dt!r} = {steps:.3g} time steps, "
                          f"more than the {MAX_STEPS:.0e} a run may take: raise dt or shorten the duration")
    n = int(round(steps))
    if n < 1:
        raise ConfigError(f"{duration_name} = {duration!r} s is shorter than one step {dt_name} = {dt!r} s")
    if building is not None:
        asm = building.assemble()
        need = 2 * 8 * (n + 1) * (5 * asm.n_dof + 4 * asm.rubber.k_e.size + 3 * asm.friction.F_f0.size + 12)
        free = _available_memory_bytes()
        if free is not None and need > free:
            raise ConfigError(f"{duration_name} / {dt_name} = {n} time steps would need about {need / 2**30:.1f} GiB, "
                              f"more than the {free / 2**30:.1f} GiB available: raise dt or shorten the duration")
    return n


def _solver(st: Mapping) -> tuple[str, tuple[str, ...], dict]:
    """The ``[solver]`` table: names and option values checked for type here, the names against
    the installed backends when the config is simulated (:func:`hbis.engine.simulate`)."""
    where = "[solver]"
    _keys(st, {"name", "fallback", "options"}, where)
    name = st.get("name", "native")
    if not isinstance(name, str):
        raise ConfigError(f"{where} name must be a solver name (see `hbis solvers`), got {name!r}")
    fallback = st.get("fallback", [])
    if not isinstance(fallback, list) or not all(isinstance(f, str) for f in fallback):
        raise ConfigError(f"{where} fallback must be an array of solver names, got {fallback!r}")
    options = st.get("options", {})
    if not isinstance(options, dict) or not all(isinstance(o, dict) for o in options.values()):
        raise ConfigError(f"{where} options must be tables [solver.options.NAME], got {options!r}")
    for backend, opts in options.items():
        for key, value in opts.items():
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(f"[solver.options.{backend}] {key} must be finite, got {value!r}")
            if not isinstance(value, (bool, int, float, str)):
                raise ConfigError(f"[solver.options.{backend}] {key} must be a number, a string or a boolean, "
                                  f"got {value!r}")
    return name, tuple(fallback), options


def parse_config(data: Mapping, path: Path | None = None) -> Config:
    """Build a :class:`Config` from a parsed TOML mapping (see the module docstring).

    Every number is checked where it is read: a number (not a string or a boolean), finite,
    inside :data:`RANGES`; products of them that the engine uses must stay below
    :data:`MAX_DERIVED`. The step count is the run's (:func:`check_steps` in
    :func:`hbis.engine.simulate`), whose time step and duration may replace the file's.
    """
    _keys(data, {"model", "load", "time", "solver", "sensors"}, "config")
    model = _table(data, "model", "config")
    _keys(model, {"base_mass_t", "story_heights_m", "superstructure", "bearings", "sliders", "dampers", "stiffening"},
          "[model]")
    ss = _superstructure(_table(model, "superstructure", "[model]"))
    bearings, sliders, dampers, springs = _devices(model)
    building = Building(_value(model, "base_mass_t", "[model]"), ss, bearings, sliders, dampers, springs)
    heights = tuple(_array(model, "story_heights_m", "[model]", 1)) if "story_heights_m" in model else ()
    if heights and len(heights) != ss.n_floors:
        raise ConfigError(f"[model] story_heights_m has {len(heights)} values, the model has {ss.n_floors} floors")
    load = _load(_table(data, "load", "config"), path.parent if path else None)
    tt = _table(data, "time", "config")
    _keys(tt, {"dt_s", "duration_s"}, "[time]")
    dt = _value(tt, "dt_s", "[time]")
    duration = _value(tt, "duration_s", "[time]", getattr(load, "duration", ...))
    solver, fallback, options = _solver(_table(data, "solver", "config", required=False))
    return Config(building, load, dt, duration, solver, fallback, options, tuple(map(float, heights)), path,
                  _sensors(data))


def load_config(path) -> Config:
    """Read and validate a TOML configuration file.

    Raises
    ------
    ConfigError
        On a missing file, invalid TOML, an unknown key or an invalid value;
        the message names the file and the key.
    """
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None
    try:
        return parse_config(data, path)
    except (HbisError, ValueError, TypeError, ArithmeticError) as exc:
        raise ConfigError(f"{path}: {exc}") from None


def _toml_value(x) -> str:
    if isinstance(x, (list, tuple)) or hasattr(x, "tolist"):
        x = x.tolist() if hasattr(x, "tolist") else x
        return "[" + ", ".join(_toml_value(v) for v in x) + "]"
    if isinstance(x, str):
        return '"' + x.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    return repr(float(x))


def config_toml(building: Building, load: Release, dt: float, duration: float, *, solver: str = "native",
                story_heights_m=(), comment: str = "", sensors: tuple[SensorEffect, ...] = ()) -> str:
    """A config file (the schema above) that reproduces ``building`` under a release ``load``.

    The superstructure is written as explicit matrices (masses, K, C: exact, whatever modal data
    it came from); :func:`load_config` of the text gives back the same building to the last
    digit (``repr`` of every float). With ``hbis simulate`` it reruns the model, with
    ``hbis earthquake`` it runs it under ground motions (the load is replaced there).

    Parameters
    ----------
    building : Building
        Bilinear bearings, Coulomb or velocity-dependent sliders, viscous dampers and stiffening
        springs (the devices of the schema), any superstructure (added DOFs included).
    load : Release
    dt, duration : float
        Time step and simulated time, s.
    solver : str
    story_heights_m : sequence of float, optional
    comment : str
        First lines of the file (each prefixed with ``#``).
    sensors : tuple of SensorEffect
        Sensor effects, written as ``[[sensors]]`` tables.

    Raises
    ------
    ConfigError
        A device or load the schema cannot express.
    """
    if building.superstructure is None:
        raise ConfigError("config_toml: the schema describes buildings with a superstructure")
    if not isinstance(load, Release):
        raise ConfigError(f"config_toml: only a release load can be written, got {type(load).__name__}")
    lines = [f"# {c}" for c in comment.splitlines()] + ["", "[model]", f"base_mass_t = {_toml_value(building.base_mass)}"]
    if len(story_heights_m):
        lines.append(f"story_heights_m = {_toml_value(list(story_heights_m))}")
    ss = building.superstructure
    lines += ["", "[model.superstructure]", f"masses_t = {_toml_value(ss.masses)}",
              f"stiffness_kN_per_m = {_toml_value(ss.K)}", f"damping_kNs_per_m = {_toml_value(ss.C)}"]
    for b in building.bearings:
        lines += ["", "[[model.bearings]]", f"k0_kN_per_m = {_toml_value(b.k0)}", f"k1_kN_per_m = {_toml_value(b.k1)}",
                  f"Q_kN = {_toml_value(b.Q)}", f"count = {int(b.count)}", f"dof = {int(b.dof)}"]
    for sl in building.sliders:
        lines += ["", "[[model.sliders]]"]
        if isinstance(sl, CoulombSliders):
            lines.append(f"mu = {_toml_value(sl.mu)}")
        else:
            lines += [f"mu_min = {_toml_value(sl.mu_min)}", f"mu_max = {_toml_value(sl.mu_max)}",
                      f"v_ref_mps = {_toml_value(sl.v_ref_mps)}", f"mu_static = {_toml_value(sl.mu_static)}"]
        lines += [f"axial_load_kN = {_toml_value(sl.axial_load_kN)}", f"count = {int(sl.count)}", f"dof = {int(sl.dof)}"]
    for d in building.dampers:
        lines += ["", "[[model.dampers]]", f"c_kNs_per_m = {_toml_value(d.c)}", f"count = {int(d.count)}",
                  f"dof = {int(d.dof)}"]
    for sp in building.springs:
        lines += ["", "[[model.stiffening]]", f"k_kN_per_m = {_toml_value(sp.k)}", f"u_s_m = {_toml_value(sp.u_s_m)}",
                  f"exponent = {_toml_value(sp.exponent)}", f"count = {int(sp.count)}", f"dof = {int(sp.dof)}"]
    lines += ["", "[load]", 'kind = "release"', f"u0_m = {_toml_value(load.u0_m)}", f"ramp_s = {_toml_value(load.ramp_s)}",
              "", "[time]", f"dt_s = {_toml_value(dt)}", f"duration_s = {_toml_value(duration)}",
              "", "[solver]", f"name = {_toml_value(solver)}"]
    for se in sensors:
        lines += ["", "[[sensors]]", f"channel = {_toml_value(se.channel)}", f"gain = {_toml_value(se.gain)}",
                  f"lag_s = {_toml_value(se.lag_s)}", f"offset = {_toml_value(se.offset)}"]
    return "\n".join(lines + [""])
