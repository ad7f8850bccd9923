"""TOML configuration → frozen model, load, time and solver descriptions.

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
    mu_percent = 1.13                   # or mu = 0.0113
    axial_load_kN = 750.0
    count = 4

    [[model.dampers]]                   # linear viscous dampers
    c_kNs_per_m = 100.0
    count = 1

    [load]
    kind = "release"                    # "release" | "ground_motion"
    u0_m = 0.1011                       # release: push displacement
    ramp_s = 0.02                       # release: duration of the load release
    # ground_motion: record = "path/to/record.AT2" (relative to this file), scale = 1.0

    [time]
    dt_s = 0.001
    duration_s = 6.0                    # ground motion: default = record length

    [solver]
    name = "native"                     # see `hbis solvers`
    fallback = []                       # backends tried when a step fails
    [solver.options.osqp]               # per-backend options overriding hbis's
    eps_abs = 1e-10
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

from hbis.errors import ConfigError, HbisError
from hbis.engine import GroundAcceleration, Release, SimulationResult, simulate_model
from hbis.engine.backends import get_backend
from hbis.model import BilinearBearing, Building, CoulombSliders, Superstructure, ViscousDamper

__all__ = ["Config", "config_toml", "load_config", "parse_config", "simulate"]


@dataclass(frozen=True)
class Config:
    """A parsed configuration: what to simulate, under what, and how.

    Attributes
    ----------
    building : Building
    load : Release or GroundAcceleration
    dt : float
        Time step, s.
    duration : float
        Simulated time, s.
    solver : str
        Backend name.
    fallback : tuple of str
    options : mapping
        Per-backend option overrides.
    story_heights_m : tuple of float
        Story heights for drifts, m (empty if not given).
    path : Path or None
        File the config was read from.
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


def _superstructure(t: Mapping) -> Superstructure:
    where = "[model.superstructure]"
    modal = {"masses_t", "frequencies_hz", "damping_ratios", "mode_shapes"}
    matrices = {"masses_t", "stiffness_kN_per_m", "damping_kNs_per_m"}
    _keys(t, modal | matrices | {"mass_scale"}, where)
    if "mode_shapes" in t or "frequencies_hz" in t:
        ss = Superstructure.from_modal(*(_get(t, k, where) for k in
                                         ("masses_t", "frequencies_hz", "damping_ratios", "mode_shapes")))
    else:
        ss = Superstructure(*(_get(t, k, where) for k in ("masses_t", "stiffness_kN_per_m", "damping_kNs_per_m")))
    return ss.scaled(t["mass_scale"]) if "mass_scale" in t else ss


def _devices(model: Mapping) -> tuple[tuple, tuple, tuple]:
    def items(key):
        val = model.get(key, [])
        if not isinstance(val, list) or not all(isinstance(x, dict) for x in val):
            raise ConfigError(f"[model] {key} must be an array of tables ([[model.{key}]])")
        return val

    bearings = []
    for i, b in enumerate(items("bearings")):
        where = f"[[model.bearings]] #{i + 1}"
        _keys(b, {"k0_kN_per_m", "k1_kN_per_m", "Q_kN", "count", "dof"}, where)
        bearings.append(BilinearBearing(_get(b, "k0_kN_per_m", where), _get(b, "k1_kN_per_m", where),
                                        _get(b, "Q_kN", where), b.get("count", 1), b.get("dof", 0)))
    sliders = []
    for i, s in enumerate(items("sliders")):
        where = f"[[model.sliders]] #{i + 1}"
        _keys(s, {"mu", "mu_percent", "axial_load_kN", "count", "dof"}, where)
        if ("mu" in s) == ("mu_percent" in s):
            raise ConfigError(f"{where}: give exactly one of 'mu' (fraction) or 'mu_percent'")
        mu = s["mu"] if "mu" in s else _number(s["mu_percent"], f"{where} mu_percent") / 100.0
        sliders.append(CoulombSliders(mu, _get(s, "axial_load_kN", where), s.get("count", 1), s.get("dof", 0)))
    dampers = []
    for i, d in enumerate(items("dampers")):
        where = f"[[model.dampers]] #{i + 1}"
        _keys(d, {"c_kNs_per_m", "count", "dof"}, where)
        dampers.append(ViscousDamper(_get(d, "c_kNs_per_m", where), d.get("count", 1), d.get("dof", 0)))
    return tuple(bearings), tuple(sliders), tuple(dampers)


def _number(x, where: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ConfigError(f"{where} must be a number, got {x!r}")
    return float(x)


def _load(t: Mapping, base: Path | None):
    where = "[load]"
    kind = _get(t, "kind", where)
    if kind == "release":
        _keys(t, {"kind", "u0_m", "ramp_s"}, where)
        return Release(_number(_get(t, "u0_m", where), f"{where} u0_m"),
                       _number(t.get("ramp_s", 0.02), f"{where} ramp_s"))
    if kind == "ground_motion":
        _keys(t, {"kind", "record", "scale"}, where)
        from hbis.io.ground_motion import read_ground_motion

        path = Path(_get(t, "record", where))
        if base is not None and not path.is_absolute():
            path = base / path
        rec = read_ground_motion(path)
        return GroundAcceleration(rec.dt, rec.acc, _number(t.get("scale", 1.0), f"{where} scale"))
    raise ConfigError(f"{where} kind must be 'release' or 'ground_motion', got {kind!r}")


def parse_config(data: Mapping, path: Path | None = None) -> Config:
    """Build a :class:`Config` from a parsed TOML mapping (see the module docstring)."""
    _keys(data, {"model", "load", "time", "solver"}, "config")
    model = _table(data, "model", "config")
    _keys(model, {"base_mass_t", "story_heights_m", "superstructure", "bearings", "sliders", "dampers"}, "[model]")
    ss = _superstructure(_table(model, "superstructure", "[model]"))
    bearings, sliders, dampers = _devices(model)
    building = Building(_get(model, "base_mass_t", "[model]"), ss, bearings, sliders, dampers)
    heights = tuple(_number(h, "[model] story_heights_m") for h in model.get("story_heights_m", []))
    if heights and len(heights) != ss.n_floors:
        raise ConfigError(f"[model] story_heights_m has {len(heights)} values, the model has {ss.n_floors} floors")
    load = _load(_table(data, "load", "config"), path.parent if path else None)
    tt = _table(data, "time", "config")
    _keys(tt, {"dt_s", "duration_s"}, "[time]")
    dt = _number(_get(tt, "dt_s", "[time]"), "[time] dt_s")
    default_duration = getattr(load, "duration", ...)
    duration = _number(_get(tt, "duration_s", "[time]", default_duration), "[time] duration_s")
    st = _table(data, "solver", "config", required=False)
    _keys(st, {"name", "fallback", "options"}, "[solver]")
    solver = st.get("name", "native")
    fallback = tuple(st.get("fallback", ()))
    options = st.get("options", {})
    for name in (solver, *fallback, *options):
        get_backend(name)
    return Config(building, load, dt, duration, solver, fallback, options, heights, path)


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
    except (HbisError, ValueError, TypeError) as exc:
        raise ConfigError(f"{path}: {exc}") from None


def simulate(config: Config, solver: str | None = None, dt: float | None = None,
             duration: float | None = None, load=None) -> SimulationResult:
    """Simulate a configuration; keyword overrides win over the file.

    Parameters
    ----------
    config : Config
    solver : str, optional
        Backend name.
    dt : float, optional
        Time step, s.
    duration : float, optional
        Simulated time, s.
    load : optional
        A load replacing the configured one (e.g. a ground motion).
    """
    cfg = replace(config, **{k: v for k, v in
                             (("solver", solver), ("dt", dt), ("duration", duration), ("load", load))
                             if v is not None})
    return simulate_model(cfg.building, cfg.load, cfg.dt, cfg.duration, cfg.solver, cfg.options, cfg.fallback)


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
                story_heights_m=(), comment: str = "") -> str:
    """A config file (the schema above) that reproduces ``building`` under a release ``load``.

    The superstructure is written as explicit matrices (masses, K, C: exact, whatever modal data
    it came from); :func:`load_config` of the text gives back the same building to the last
    digit (``repr`` of every float). With ``hbis simulate`` it reruns the model, with
    ``hbis earthquake`` it runs it under ground motions (the load is replaced there).

    Parameters
    ----------
    building : Building
        Bilinear bearings, Coulomb sliders and viscous dampers (the devices of the schema).
    load : Release
    dt, duration : float
        Time step and simulated time, s.
    solver : str
    story_heights_m : sequence of float, optional
    comment : str
        First lines of the file (each prefixed with ``#``).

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
        if not isinstance(sl, CoulombSliders):
            raise ConfigError(f"config_toml: {type(sl).__name__} has no entry in the config schema")
        lines += ["", "[[model.sliders]]", f"mu = {_toml_value(sl.mu)}", f"axial_load_kN = {_toml_value(sl.axial_load_kN)}",
                  f"count = {int(sl.count)}", f"dof = {int(sl.dof)}"]
    for d in building.dampers:
        lines += ["", "[[model.dampers]]", f"c_kNs_per_m = {_toml_value(d.c)}", f"count = {int(d.count)}",
                  f"dof = {int(d.dof)}"]
    lines += ["", "[load]", 'kind = "release"', f"u0_m = {_toml_value(load.u0_m)}", f"ramp_s = {_toml_value(load.ramp_s)}",
              "", "[time]", f"dt_s = {_toml_value(dt)}", f"duration_s = {_toml_value(duration)}",
              "", "[solver]", f"name = {_toml_value(solver)}", ""]
    return "\n".join(lines)
