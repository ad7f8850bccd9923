"""Time loop of the mixed Lagrangian formulation, the one :func:`simulate`, and the simulation result.

:func:`simulate` is the entry point (``hbis.simulate`` and ``hbis.engine.simulate``): it takes a
:class:`~hbis.model.Building` with a load, a time step and a duration, or a parsed
:class:`~hbis.config.Config` that carries all of them (keyword arguments override the file),
checks the step count, the backend names and the result, and returns the
:class:`SimulationResult`.  :func:`simulate_model` is its Building-level implementation, the
time loop itself, for callers that have checked their input (identification, the loops).
This module is not called ``simulate`` so that ``hbis.engine.simulate`` stays the function.

:func:`simulate_model` runs a :class:`~hbis.model.Building` under a load.  The whole
loop runs compiled (:func:`hbis.engine.kernel.run`); with ``solver="native"`` it
solves each step's box QP itself, with any other backend it calls the backend's
Python session from the compiled loop.  Each backend answer is checked by its
KKT (natural) residual; a failed or inaccurate step raises
:class:`~hbis.errors.StepError` naming the step, the time and the solver, unless
a fallback chain is given, whose solvers are tried in order for that step.

What depends only on the model and the time step (the assembly, the step
matrices) and on the load and the time grid (P(t), the initial state) is set up
once and kept for later calls with the same (immutable) building and load
objects, as long as they live.
The result's energy histories, absolute accelerations and stick flags are
computed when first read.
"""

from __future__ import annotations

import time as _time
import weakref
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np

from hbis.errors import ConfigError, ModelError, SolverNotFound, StepError
from hbis.engine import kernel
from hbis.engine.backends import get_backend
from hbis.engine.energy import EnergyTerms, energy_terms
from hbis.model import Assembly, Building

__all__ = ["SimulationResult", "check_finite", "check_positive_definite", "simulate", "simulate_model", "step_data"]


class _Run(NamedTuple):
    """The set-up of one simulation, shared by every call with the same building,
    load, time step and duration."""

    asm: Assembly
    sd: kernel.StepData
    dims: tuple
    time: np.ndarray
    P: np.ndarray
    ground_acceleration: np.ndarray
    row0: tuple  # initial rows of u, v, a, u_p, F_e, F_h, F_p, F_f, F̄_f, F_cap
    act0: np.ndarray  # initial active pattern


@dataclass(frozen=True)
class SimulationResult:
    """Response of a building; arrays have one row per time sample.

    Attributes
    ----------
    time : ndarray (nt,)
        s, from 0.
    u, v, a : ndarray (nt, n)
        Displacement (m), velocity (m/s) and acceleration (m/s²) relative to the
        ground; columns = DOFs, base first.
    a_abs : ndarray (nt, n)
        Absolute acceleration, m/s² (computed when first read).
    F_e, F_h, F_p, u_p : ndarray (nt, R)
        Per lumped rubber group: series-spring force F_e (= the bearing force),
        hardening-spring force F_h, plastic-slider force F_p (kN), plastic slip
        u_p (m).  F_e = F_h + F_p (Eq 4.9).
    F_f : ndarray (nt, F)
        Friction force of each lumped slider group at each sample, kN.
    F_f_mean : ndarray (nt, F)
        Step-mean friction force of the step ending at each sample, kN.
    stick : ndarray (nt, F) of bool
        The group is stuck at the sample (computed when first read).
    energy : EnergyTerms
        Energy histories, kN·m (computed when first read).
    solver : str
        Backend that solved the steps (``solver_steps`` says how many each, if
        a fallback was used).
    solver_steps : mapping str -> int
        Number of steps each backend solved.
    max_kkt_residual : float
        Largest KKT residual of the per-step answers (fraction of capacity).
    wall_s : float
        Wall time of the loop, s.
    """

    time: np.ndarray
    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    F_e: np.ndarray
    F_h: np.ndarray
    F_p: np.ndarray
    u_p: np.ndarray
    F_f: np.ndarray
    F_f_mean: np.ndarray
    solver: str
    solver_steps: Mapping[str, int] = field(default_factory=dict)
    max_kkt_residual: float = 0.0
    wall_s: float = 0.0
    _run: _Run | None = field(default=None, repr=False, compare=False)
    _F_cap: np.ndarray | None = field(default=None, repr=False, compare=False)

    @cached_property
    def a_abs(self) -> np.ndarray:
        """Absolute acceleration, m/s²."""
        return self.a + self._run.ground_acceleration[:, None]

    @cached_property
    def stick(self) -> np.ndarray:
        """Stuck flags (nt, F): the group's DOF at rest and its force below the breakaway capacity."""
        sd = self._run.sd
        return (self.v[:, sd.fdof] == 0.0) & (np.abs(self.F_f) < sd.hold)

    @cached_property
    def energy(self) -> EnergyTerms:
        """Energy histories (Eq 4.37)."""
        return energy_terms(self._run.asm, self._run.P, self.u, self.v, self.F_e, self.F_h, self.u_p, self._F_cap)

    @property
    def dt(self) -> float:
        """Time step, s."""
        return float(self.time[1] - self.time[0])

    @property
    def energy_balance_error(self) -> float:
        """max |E_K + E_VD + E_S + E_D − E_I| / max E_I over the run (Eq 4.37)."""
        return self.energy.relative_balance_error

    def stick_phases(self, group: int = 0) -> list[tuple[float, float]]:
        """Intervals (start, end), s, during which friction group ``group`` sticks."""
        s = self.stick[:, group].astype(np.int8)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], s, [0]])))
        return [(float(self.time[a]), float(self.time[b - 1])) for a, b in zip(edges[::2], edges[1::2])]

    def to_npz(self, path) -> None:
        """Write the result as ``.npz`` (keys: time, u, v, a, a_abs, F_e, F_h, F_p,
        u_p, F_f, and the energy terms; single-group forces as 1-D arrays)."""
        def col(x):
            return x[:, 0] if x.shape[1] == 1 else x

        e = self.energy
        np.savez(
            path, time=self.time, u=self.u, v=self.v, a=self.a, a_abs=self.a_abs,
            F_e=col(self.F_e), F_h=col(self.F_h), F_p=col(self.F_p), u_p=col(self.u_p),
            F_f=col(self.F_f), E_kinetic=e.kinetic, E_strain_superstructure=e.strain_superstructure,
            E_strain_rubber=e.strain_rubber, E_viscous=e.viscous, E_plastic_rubber=e.plastic_rubber,
            E_friction=e.friction, E_input=e.input, E_balance_error=e.balance_error,
            energy_balance_error=np.float64(self.energy_balance_error), solver=self.solver,
        )


def check_positive_definite(D: np.ndarray) -> None:
    """Raise :class:`ModelError` unless D is symmetric positive definite.

    A singular D means that two devices share kinematics and carry no elastic
    compliance between them (e.g. two slider groups on one rigid DOF): only the
    sum of their forces is determined.  Lump such devices (the assembly does so
    for sliders on one DOF).
    """
    try:
        np.linalg.cholesky(D)
    except np.linalg.LinAlgError:
        w = np.linalg.eigvalsh(0.5 * (D + D.T))
        raise ModelError(
            "the MLF matrix D is not positive definite (eigenvalues "
            f"{np.array2string(w, precision=3)}): devices that share kinematics without "
            "compliance make it singular; lump them into one group"
        ) from None


def step_data(asm: Assembly, h: float) -> kernel.StepData:
    """Precompute the step-independent arrays of the MLF step (see ``kernel``);
    raise :class:`ModelError` if D is not positive definite."""
    rb, fr = asm.rubber, asm.friction
    fdof = np.array([int(np.flatnonzero(fr.B[:, j])[0]) for j in range(fr.F_f0.size)], dtype=np.int64)
    c = np.ascontiguousarray
    sd = kernel.build_step_data(c(np.diag(asm.M)), c(asm.C), c(asm.K), c(rb.B), c(rb.k_e), c(rb.k_h),
                                c(rb.F_y), c(fr.B), c(fr.F_f0), c(fr.laws), fdof, c(asm.springs), float(h))
    if sd.Dn.size:
        check_positive_definite(sd.Dn)
    return sd


def _time_grid(dt: float, duration: float) -> np.ndarray:
    if not (np.isfinite(dt) and dt > 0):
        raise ConfigError(f"time step dt must be > 0 s, got {dt!r}")
    if not (np.isfinite(duration) and duration > 0):
        raise ConfigError(f"duration must be > 0 s, got {duration!r}")
    nsteps = int(round(duration / dt))
    if nsteps < 1:
        raise ConfigError(f"duration {duration} s is shorter than one step of {dt} s")
    return np.arange(nsteps + 1) * dt


class _SetupCache:
    """Set-ups keyed by the identity of immutable model objects and by plain
    values; an entry goes when one of its objects is garbage-collected."""

    def __init__(self):
        self._entries: dict = {}

    def get(self, objects: tuple, values: tuple, build):
        """The entry of ``objects`` and ``values``; ``build()`` makes a missing one."""
        key = tuple(id(obj) for obj in objects) + values
        hit = self._entries.get(key)
        if hit is not None:
            return hit[0]
        entry = build()

        def drop(_, key=key, entries=self._entries):
            entries.pop(key, None)

        self._entries[key] = (entry, [weakref.ref(obj, drop) for obj in objects])
        return entry


_MODELS = _SetupCache()
_RUNS = _SetupCache()


def _model(building: Building, dt: float):
    """Assembly, step data and :func:`kernel.sizes` of a building at time step ``dt``."""
    def build():
        asm = building.assemble()
        sd = step_data(asm, dt)
        return asm, sd, kernel.sizes(asm.n_dof, asm.rubber.k_e.size, asm.friction.F_f0.size)

    return _MODELS.get((building,), (dt,), build)


def _setup(building: Building, load, dt: float, duration: float) -> _Run:
    """The :class:`_Run` of a simulation: model, time grid, P(t) and the initial rows."""
    def build():
        t = _time_grid(dt, duration)
        asm, sd, dims = _model(building, dt)
        P = np.ascontiguousarray(load.forces(asm, t), dtype=float)
        s0 = load.initial_state(asm)
        rb, fr = asm.rubber, asm.friction
        Fe = rb.k_e * (rb.B.T @ s0.u - s0.up)
        Fh = rb.k_h * s0.up
        Fp = Fe - Fh
        a = sd.minv * (P[0] - asm.C @ s0.v - asm.K @ s0.u - rb.B @ Fe - fr.B @ s0.Ff - asm.spring_forces(s0.u))
        act = np.concatenate([np.where(np.abs(Fp) >= rb.F_y * (1 - 1e-12), np.sign(Fp), 0),
                              np.where(np.abs(s0.Ff) >= fr.F_f0 * (1 - 1e-12), np.sign(s0.Ff), 0)])
        row0 = (s0.u, s0.v, a, s0.up, Fe, Fh, Fp, s0.Ff, s0.Ff, np.abs(s0.Ff))
        return _Run(asm, sd, dims, t, P, load.ground_acceleration(t), row0, act.astype(np.int64))

    return _RUNS.get((building, load), (dt, duration), build)


#: An empty backend chain (tolerances, step counts, shared arrays): the loop solves natively.
_NATIVE = (np.zeros(0), np.zeros(0, dtype=np.int64), (np.zeros(0),) * 4)


def simulate_model(
    building: Building,
    load,
    dt: float,
    duration: float,
    solver: str = "native",
    options: Mapping[str, Mapping[str, Any]] | None = None,
    fallback: Sequence[str] = (),
) -> SimulationResult:
    """Simulate ``building`` under ``load`` with the MLF time step.

    Parameters
    ----------
    building : Building
    load : Release, GroundAcceleration or ForceHistory
    dt : float
        Time step h, s.
    duration : float
        Simulated time, s.
    solver : str
        Backend name (see :func:`hbis.engine.backends.available_backends`).
    options : mapping, optional
        Per-backend options overriding hbis's defaults: ``{"osqp": {"eps_abs": 1e-8}}``.
    fallback : sequence of str
        Backends tried in order for a step the main solver fails on.

    Returns
    -------
    SimulationResult
    """
    chain = [get_backend(solver)] + [get_backend(name) for name in fallback]
    run = _setup(building, load, dt, duration)
    sd, nt = run.sd, run.time.size
    st = tuple(np.empty((nt, r.size)) for r in run.row0)
    for arr, r in zip(st, run.row0):
        arr[0] = r
    act = run.act0.copy()
    kkt = np.zeros(nt)
    native = chain[0].compiled  # solved inside the compiled loop; the fallbacks are not used
    sessions = []
    if native:
        tols, used, io = _NATIVE
    else:
        tols, used = np.zeros(len(chain)), np.zeros(len(chain), dtype=np.int64)
        io = tuple(np.zeros(sd.U.size) for _ in range(4))  # x, q, lb, ub, shared with the sessions
        ub = (sd.U > 0).astype(float)
        options = options or {}
        for k, b in enumerate(chain):
            opts = {**b.defaults, **options.get(b.name, {})}
            tols[k] = float(opts.pop("check_tol", b.check_tol))
            sessions.append(b.setup(sd.Dn, -ub, ub, opts))
    with kernel.bind_sessions(sessions, io):
        start = _time.perf_counter()
        failed = kernel.run(run.dims, sd, run.P, *st, act, kkt, tols, used, io)
        wall = _time.perf_counter() - start
    if failed >= 0:
        names = " → ".join(b.name for b in chain)
        raise StepError(f"step {failed} (t = {run.time[failed + 1]:.6f} s): solver {names} failed or was "
                        f"inaccurate (KKT residual above {', '.join(f'{x:.0e}' for x in tols)})")
    counts = {chain[0].name: nt - 1} if native else {b.name: int(k) for b, k in zip(chain, used)}
    names = [name for name, k in counts.items() if k]
    u, v, a, up, Fe, Fh, Fp, Ff, Ffm, Fcap = st
    return SimulationResult(
        run.time.copy(), u, v, a, Fe, Fh, Fp, up, Ff, Ffm,
        solver=names[0] if len(names) == 1 else "+".join(names), solver_steps=counts,
        max_kkt_residual=float(kkt.max()), wall_s=wall, _run=run, _F_cap=Fcap,
    )


def simulate(
    model,
    load=None,
    *,
    dt: float | None = None,
    duration: float | None = None,
    solver: str | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    fallback: Sequence[str] | None = None,
) -> SimulationResult:
    """Simulate a building under a load, or a parsed configuration; the one entry point.

    ``simulate(building, Release(0.1011), dt=0.001, duration=6.0)`` and
    ``simulate(load_config("examples/augusta_test9.toml"))`` run the same time loop
    (:func:`simulate_model`); with a config every argument given overrides the file's value.

    Parameters
    ----------
    model : Building or Config
        The building to run, or a :class:`~hbis.config.Config` (which carries the building, the
        load, the time step, the duration and the solver settings).
    load : Release, GroundAcceleration or ForceHistory
        The load (:mod:`hbis.model.loads`); needed with a building, replaces a config's.
    dt : float
        Time step h, s; needed with a building.
    duration : float
        Simulated time, s; with a building, default the load's own duration (the length of a
        ground-motion record) where it has one.  With a config the file's ``duration_s`` stays
        unless given, also when ``load`` is replaced.
    solver : str
        Backend name (see :func:`hbis.engine.backends.available_backends`); default
        ``"native"`` or the config's.
    options : mapping, optional
        Per-backend options overriding hbis's defaults, ``{"osqp": {"eps_abs": 1e-8}}``; replaces
        a config's ``[solver.options]`` as a whole.
    fallback : sequence of str, optional
        Backends tried in order for a step the main solver fails on; replaces a config's.

    Returns
    -------
    SimulationResult

    Raises
    ------
    ConfigError
        A time step or duration that cannot be run (:func:`hbis.config.check_steps`; the message
        names the config key or the keyword), a backend named in the config file that is not
        installed here (the message names the file and the key), or a result holding NaN or inf
        (:func:`check_finite`).
    SolverNotFound
        A backend given as an argument that is not installed here.
    ModelError, StepError
        As :func:`simulate_model`.
    TypeError
        ``model`` is neither a Building nor a Config, or a building comes without its load or
        time step.
    """
    from hbis.config import Config, check_steps  # parsing and step checks only; no cycle

    if isinstance(model, Config):
        origin = f"{model.path}: " if model.path is not None else ""
        named = [] if solver is not None else [("[solver] name", model.solver)]
        named += [] if fallback is not None else [("[solver] fallback", n) for n in model.fallback]
        named += [] if options is not None else [(f"[solver.options.{n}]", n) for n in model.options]
        for key, name in named:  # the config's names, checked here: parsing imports no backend
            try:
                get_backend(name)
            except SolverNotFound as exc:
                raise ConfigError(f"{origin}{key}: {exc}") from None
        building = model.building
        load = model.load if load is None else load
        dt_name = "dt" if dt is not None else "[time] dt_s"
        duration_name = "duration" if duration is not None else "[time] duration_s"
        dt = model.dt if dt is None else dt
        duration = model.duration if duration is None else duration
        solver = model.solver if solver is None else solver
        options = model.options if options is None else options
        fallback = model.fallback if fallback is None else fallback
        error = ConfigError
    elif isinstance(model, Building):
        if load is None:
            raise TypeError("simulate(building, load, dt=..., duration=...): a building needs its load "
                            "(Release, GroundAcceleration or ForceHistory)")
        if dt is None:
            raise TypeError("simulate(building, load, dt=...): a building needs the time step dt, s")
        if duration is None:
            duration = getattr(load, "duration", None)
            if duration is None:
                raise TypeError(f"simulate(building, load, dt=..., duration=...): a {type(load).__name__} "
                                "has no duration of its own; give duration, s")
        building, origin, dt_name, duration_name, error = model, "", "dt", "duration", ModelError
        solver = "native" if solver is None else solver
        fallback = () if fallback is None else fallback
    else:
        raise TypeError(f"simulate: model must be a Building or a Config, got {type(model).__name__}")
    try:
        check_steps(dt, duration, building, dt_name=dt_name, duration_name=duration_name)
    except ConfigError as exc:
        raise ConfigError(f"{origin}{exc}") from None
    res = simulate_model(building, load, dt, duration, solver, options, tuple(fallback))
    check_finite(res, origin, error)
    return res


def check_finite(res: SimulationResult, origin: str = "", error: type[Exception] = ConfigError) -> None:
    """Raise ``error`` (:class:`ConfigError`; :func:`simulate` gives a building's
    :class:`ModelError`) if a history of ``res`` holds NaN or inf.

    Checked: every history a result file holds (displacements, velocities, accelerations,
    device forces and the energy terms).  The message, prefixed with ``origin`` (the config
    file), names the first non-finite sample, so that magnitudes that overflow the time loop
    give an error, never a result file with NaN/inf.
    """
    e = res.energy
    histories = [(name, getattr(res, name)) for name in ("u", "v", "a", "a_abs", "F_e", "F_h", "F_p", "u_p", "F_f")]
    histories += [(f"energy ({name})", np.asarray(getattr(e, name)).reshape(res.time.size, -1))
                  for name in ("kinetic", "strain_superstructure", "strain_rubber", "viscous", "plastic_rubber",
                               "friction", "input")]
    for name, x in histories:
        bad = np.flatnonzero(~np.isfinite(x).all(axis=1)) if x.size else ()
        if len(bad):
            raise error(f"{origin}the simulation gave a non-finite {name} from t = {res.time[bad[0]]:.6g} s "
                        "on: the magnitudes (masses, stiffnesses, loads, time step) overflow the time step; "
                        "check them")
