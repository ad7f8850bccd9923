"""Time loop of the mixed Lagrangian formulation and the simulation result.

:func:`simulate_model` runs a :class:`~hbis.model.Building` under a load.  With
``solver="native"`` the whole loop runs compiled (:func:`hbis.engine.kernel.run_native`);
with any other backend a Python loop calls the same compiled predictor and
corrector around the backend's solve.  Each backend answer is checked by its
KKT (natural) residual; a failed or inaccurate step raises
:class:`~hbis.errors.StepError` naming the step, the time and the solver, unless
a fallback chain is given, whose solvers are tried in order for that step.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from hbis.errors import ConfigError, ModelError, StepError
from hbis.engine import kernel
from hbis.engine.backends import get_backend
from hbis.engine.energy import EnergyTerms, energy_terms
from hbis.model import Assembly, Building

__all__ = ["SimulationResult", "simulate_model", "step_data", "check_positive_definite"]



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
        Absolute acceleration, m/s².
    F_e, F_h, F_p, u_p : ndarray (nt, R)
        Per lumped rubber group: series-spring force F_e (= the bearing force),
        hardening-spring force F_h, plastic-slider force F_p (kN), plastic slip
        u_p (m).  F_e = F_h + F_p (Eq 4.9).
    F_f : ndarray (nt, F)
        Friction force of each lumped slider group at each sample, kN.
    F_f_mean : ndarray (nt, F)
        Step-mean friction force of the step ending at each sample, kN.
    stick : ndarray (nt, F) of bool
        The group is stuck at the sample.
    energy : EnergyTerms
    solver : str
        Backend that solved the steps (``solver_steps`` says how many each, if
        a fallback was used).
    max_kkt_residual : float
        Largest KKT residual of the per-step answers (fraction of capacity).
    wall_s : float
        Wall time of the loop, s.
    """

    time: np.ndarray
    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    a_abs: np.ndarray
    F_e: np.ndarray
    F_h: np.ndarray
    F_p: np.ndarray
    u_p: np.ndarray
    F_f: np.ndarray
    F_f_mean: np.ndarray
    stick: np.ndarray
    energy: EnergyTerms
    solver: str
    solver_steps: Mapping[str, int] = field(default_factory=dict)
    max_kkt_residual: float = 0.0
    wall_s: float = 0.0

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
                                c(rb.F_y), c(fr.B), c(fr.F_f0), c(fr.laws), fdof, float(h))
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
    options = dict(options or {})
    chain = [get_backend(solver)] + [get_backend(name) for name in fallback]
    asm = building.assemble()
    t = _time_grid(dt, duration)
    sd = step_data(asm, dt)
    P = np.ascontiguousarray(load.forces(asm, t))
    s0 = load.initial_state(asm)
    nt, n = t.size, asm.n_dof
    R, F = asm.rubber.k_e.size, asm.friction.F_f0.size
    u, v, a = np.zeros((nt, n)), np.zeros((nt, n)), np.zeros((nt, n))
    up, Fe, Fh, Fp = (np.zeros((nt, R)) for _ in range(4))
    Ff, Ffm, Fcap = np.zeros((nt, F)), np.zeros((nt, F)), np.zeros((nt, F))
    u[0], v[0], up[0] = s0.u, s0.v, s0.up
    bu0 = asm.rubber.B.T @ s0.u
    Fe[0] = asm.rubber.k_e * (bu0 - s0.up)
    Fh[0] = asm.rubber.k_h * s0.up
    Fp[0] = Fe[0] - Fh[0]
    Ff[0] = Ffm[0] = s0.Ff
    Fcap[0] = np.abs(s0.Ff)
    a[0] = sd.minv * (P[0] - asm.C @ v[0] - asm.K @ u[0] - asm.rubber.B @ Fe[0] - asm.friction.B @ Ff[0])
    act = np.zeros(R + F, dtype=np.int64)
    act[:R] = np.where(np.abs(Fp[0]) >= asm.rubber.F_y * (1 - 1e-12), np.sign(Fp[0]), 0).astype(np.int64)
    act[R:] = np.where(np.abs(s0.Ff) >= asm.friction.F_f0 * (1 - 1e-12), np.sign(s0.Ff), 0).astype(np.int64)
    kkt = np.zeros(nt)
    sessions, tols = [], np.zeros(len(chain))
    if chain[0].name != "native":
        ub = (sd.U > 0).astype(float)
        for k, b in enumerate(chain):
            opts = {**b.defaults, **options.get(b.name, {})}
            tols[k] = float(opts.pop("check_tol", b.check_tol))
            sessions.append(b.setup(sd.Dn, -ub, ub, opts))
    used = np.zeros(len(chain), dtype=np.int64)
    kernel._ACTIVE.sessions = sessions
    start = _time.perf_counter()
    if chain[0].name == "native":
        kernel.run_native(sd, P, u, v, a, up, Fe, Fh, Fp, Ff, Ffm, Fcap, act, kkt)
        failed = -1
    else:
        try:
            failed = kernel.run_backends(sd, P, u, v, a, up, Fe, Fh, Fp, Ff, Ffm, Fcap, act, kkt, tols, used)
        finally:
            kernel._ACTIVE.sessions = []
    if failed >= 0:
        names = " → ".join(b.name for b in chain)
        raise StepError(f"step {failed} (t = {t[failed + 1]:.6f} s): solver {names} failed or was "
                        f"inaccurate (KKT residual above {', '.join(f'{x:.0e}' for x in tols)})")
    counts = {"native": nt - 1} if chain[0].name == "native" else {b.name: int(k) for b, k in zip(chain, used)}
    wall = _time.perf_counter() - start
    ug = load.ground_acceleration(t)
    stick = np.zeros((nt, F), dtype=bool)
    for j in range(F):
        d = sd.fdof[j]
        stick[:, j] = (v[:, d] == 0.0) & (np.abs(Ff[:, j]) < asm.friction.F_static[j])
    energy = energy_terms(asm, P, u, v, Fe, Fh, up, Fcap)
    used = [name for name, k in counts.items() if k]
    return SimulationResult(
        t, u, v, a, a + ug[:, None], Fe, Fh, Fp, up, Ff, Ffm, stick, energy,
        solver=used[0] if len(used) == 1 else "+".join(used), solver_steps=counts,
        max_kkt_residual=float(kkt.max()), wall_s=wall,
    )
