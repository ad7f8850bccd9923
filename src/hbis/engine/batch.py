"""Batched simulation: a whole population of candidate models in one compiled call.

Identification evaluates thousands of candidate models of one topology (same
DOFs, same device columns, different parameters).  :func:`simulate_batch` builds
every candidate's step matrices and runs its time loop inside one numba
function, chunks of candidates in parallel threads (the loop releases the
GIL), with the native exact box solver.  It shares every line of physics with :func:`hbis.engine.simulate_model`
(:func:`hbis.engine.kernel.build_step_data` and
:func:`hbis.engine.kernel.run`), so a batch row equals the single
simulation of that candidate to round-off (the compiler may order the same
floating-point operations differently in the parallel function).

Loads must be separable, P(t) = P0 · f(t): the release of a push load
(:class:`~hbis.engine.loads.Release`, P0 from each candidate's pushed state) and
a ground acceleration (:class:`~hbis.engine.loads.GroundAcceleration`, P0 = −M·1).

:func:`simulate_release` is the one release-test simulation of the identification and the
loop: candidates of any topologies, each simulated from the start of its release ramp and
sampled on the records' time axis, which starts at the slip onset
(:meth:`~hbis.engine.loads.Release.slip_delay`).
"""

from __future__ import annotations

import functools
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numba as nb
import numpy as np

from hbis.engine import kernel
from hbis.model.loads import GroundAcceleration, Release
from hbis.engine.timeloop import _time_grid
from hbis.errors import ConfigError, ModelError

__all__ = ["BatchModel", "BatchResult", "ReleaseResponse", "simulate_batch", "simulate_release"]


@dataclass(frozen=True)
class BatchModel:
    """Parameters of ``nc`` candidate models of one topology.

    Attributes
    ----------
    m : ndarray (nc, n)
        Diagonal masses, t.
    C, K : ndarray (nc, n, n)
        Damping (kN·s/m) and stiffness (kN/m) matrices.
    Br : ndarray (n, R)
        Rubber device map (shared).
    ke, kh, Fy : ndarray (nc, R)
        Rubber springs (kN/m) and plastic strengths (kN).
    Bf : ndarray (n, F)
        Friction device map (shared).
    Ff0 : ndarray (nc, F)
        Largest friction forces (Coulomb: sliding forces), kN.
    laws : ndarray (nc, K, 6), optional
        Member friction laws (see :class:`hbis.model.FrictionGroups`); default
        Coulomb groups with the forces ``Ff0``.
    springs : ndarray (nc, S, 4), optional
        Stiffening springs (rows of :class:`hbis.model.Assembly`, the same DOFs for every
        candidate); default none.
    """

    m: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Br: np.ndarray
    ke: np.ndarray
    kh: np.ndarray
    Fy: np.ndarray
    Bf: np.ndarray
    Ff0: np.ndarray
    laws: np.ndarray | None = None
    springs: np.ndarray | None = None

    def __post_init__(self):
        if self.springs is None:
            object.__setattr__(self, "springs", np.zeros((self.m.shape[0], 0, 4)))
        if self.laws is None:
            nc, F = np.shape(self.Ff0)
            laws = np.ones((nc, F, 6))
            laws[:, :, 0] = np.arange(F)
            laws[:, :, 1] = self.Ff0
            object.__setattr__(self, "laws", laws)

    @property
    def F_static(self) -> np.ndarray:
        """Breakaway force of each group, kN (nc, F)."""
        out = np.zeros(np.shape(self.Ff0))
        for k in range(self.laws.shape[1]):
            g = self.laws[:, k, 0].astype(int)
            np.add.at(out, (np.arange(out.shape[0]), g), self.laws[:, k, 1] * self.laws[:, k, 5])
        return out

    @property
    def size(self) -> int:
        """Number of candidates."""
        return self.m.shape[0]

    @classmethod
    def from_buildings(cls, buildings) -> "BatchModel":
        """Stack the assemblies of buildings that share one topology."""
        asms = [b.assemble() for b in buildings]
        if not asms:
            raise ModelError("a batch needs at least one building")
        first = asms[0]
        for k, a in enumerate(asms[1:], 1):
            if (a.M.shape != first.M.shape or not np.array_equal(a.rubber.B, first.rubber.B)
                    or not np.array_equal(a.friction.B, first.friction.B)
                    or a.friction.laws.shape != first.friction.laws.shape
                    or not np.array_equal(a.springs[:, 0], first.springs[:, 0])):
                raise ModelError(f"building {k} of the batch has another topology (DOFs or device groups)")
        return cls(
            np.array([np.diag(a.M) for a in asms]), np.array([a.C for a in asms]), np.array([a.K for a in asms]),
            first.rubber.B, np.array([a.rubber.k_e for a in asms]), np.array([a.rubber.k_h for a in asms]),
            np.array([a.rubber.F_y for a in asms]), first.friction.B, np.array([a.friction.F_f0 for a in asms]),
            np.array([a.friction.laws for a in asms]), np.array([a.springs for a in asms]),
        )


@dataclass(frozen=True)
class BatchResult:
    """Responses of a batch; arrays (nc, nt, n) relative to the ground.

    Attributes
    ----------
    time : ndarray (nt,)
    u, v, a : ndarray (nc, nt, n)
        m, m/s, m/s².
    a_abs : ndarray (nc, nt, n)
        Absolute accelerations, m/s².
    ok : ndarray (nc,) of bool
        False where a candidate's D matrix is not positive definite (its
        response is then left at zero).
    """

    time: np.ndarray
    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    a_abs: np.ndarray
    ok: np.ndarray


@nb.njit(nogil=True, cache=True, error_model="numpy")
def _run_batch(dims, c0, c1, m, C, K, Br, ke, kh, Fy, Bf, Ff0, laws, fdof, springs, h, P0, f, u0, up0, Ff_init, u, v, a,
               ok):
    """Candidates c0 ≤ c < c1, one after the other (threads run chunks side by
    side; numba's ``prange`` was slower per candidate here)."""
    nc, nt, n = u.shape
    R = ke.shape[1]
    F = Ff0.shape[1]
    for c in range(c0, c1):
        sd = kernel.build_step_data(m[c], C[c], K[c], Br, ke[c], kh[c], Fy[c], Bf, Ff0[c], laws[c], fdof, springs[c], h)
        if not kernel.is_positive_definite(sd.Dn):
            ok[c] = False
            continue
        P = np.empty((nt, n))
        for i in range(nt):
            for k in range(n):
                P[i, k] = P0[c, k] * f[i]
        up = np.zeros((nt, R))
        Fe = np.zeros((nt, R))
        Fh = np.zeros((nt, R))
        Fp = np.zeros((nt, R))
        Ff = np.zeros((nt, F))
        Ffm = np.zeros((nt, F))
        Fcap = np.zeros((nt, F))
        act = np.zeros(R + F, dtype=np.int64)
        uc, vc, ac = u[c], v[c], a[c]
        for k in range(n):
            uc[0, k] = u0[c, k]
        res = P[0] - C[c] @ vc[0] - K[c] @ uc[0]
        for r in range(R):
            up[0, r] = up0[c, r]
            bu = 0.0
            for k in range(n):
                bu += Br[k, r] * uc[0, k]
            Fe[0, r] = ke[c, r] * (bu - up[0, r])
            Fh[0, r] = kh[c, r] * up[0, r]
            Fp[0, r] = Fe[0, r] - Fh[0, r]
            if abs(Fp[0, r]) >= Fy[c, r] * (1 - 1e-12) and Fy[c, r] > 0:
                act[r] = 1 if Fp[0, r] > 0 else -1
            for k in range(n):
                res[k] -= Br[k, r] * Fe[0, r]
        for j in range(F):
            Ff[0, j] = Ff_init[c, j]
            Ffm[0, j] = Ff_init[c, j]
            if Ff0[c, j] > 0 and abs(Ff_init[c, j]) >= Ff0[c, j] * (1 - 1e-12):
                act[R + j] = 1 if Ff_init[c, j] > 0 else -1
            for k in range(n):
                res[k] -= Bf[k, j] * Ff_init[c, j]
        for s in range(springs.shape[1]):
            d = int(springs[c, s, 0])
            res[d] -= kernel.spring_force(springs[c], s, uc[0, d])
        for k in range(n):
            ac[0, k] = res[k] / m[c, k]
        none = np.zeros(0)  # no backend chain: the native solver
        kernel.run(dims, sd, P, uc, vc, ac, up, Fe, Fh, Fp, Ff, Ffm, Fcap, act, np.zeros(nt), none,
                   np.zeros(0, dtype=np.int64), (none, none, none, none))
        ok[c] = True


def available_cpus() -> list[int]:
    """The CPUs this process may run on (its affinity: a cgroup or ``taskset`` limit counts)."""
    if hasattr(os, "sched_getaffinity"):
        return sorted(os.sched_getaffinity(0))
    return list(range(os.cpu_count() or 1))


@functools.cache
def _pool() -> ThreadPoolExecutor:
    """The worker threads of :func:`simulate_batch`, one per core, made once: starting them for
    every call cost 0.3 ms, a tenth of simulating a dozen release candidates
    (solvers_bench/loop_speed.py). A call asking for more threads than cores queues its chunks."""
    return ThreadPoolExecutor(len(available_cpus()), thread_name_prefix="hbis-batch")


os.register_at_fork(after_in_child=_pool.cache_clear)  # a forked child has none of the parent's threads


def simulate_batch(batch: BatchModel, load, dt: float, duration: float, threads: int | None = None) -> BatchResult:
    """Simulate every candidate of ``batch`` under ``load`` (native solver).

    Parameters
    ----------
    batch : BatchModel
    load : Release or GroundAcceleration
    dt, duration : float
        Time step and simulated time, s.
    threads : int, optional
        Threads running chunks of candidates side by side (default: the number
        of CPUs this process may run on; the compiled loop releases the GIL).
    """
    t = _time_grid(dt, duration)
    nc, n = batch.m.shape
    if isinstance(load, Release):
        u0, up0, Ff_init, P0 = load.pushed_state(n, batch.Br, batch.ke, batch.kh, batch.Fy, batch.Bf, batch.F_static,
                                                 batch.springs)
        f = load.time_function(t)
        ug = None  # no ground motion: the absolute acceleration is the relative one
    elif isinstance(load, GroundAcceleration):
        u0 = np.zeros((nc, n))
        up0 = np.zeros_like(batch.ke)
        Ff_init = np.zeros_like(batch.Ff0)
        P0 = -batch.m
        f = ug = load.ground_acceleration(t)
    else:
        raise ConfigError(f"simulate_batch takes a Release or a GroundAcceleration load, got {type(load).__name__}")
    fdof = np.array([int(np.flatnonzero(batch.Bf[:, j])[0]) for j in range(batch.Bf.shape[1])], dtype=np.int64)
    u = np.zeros((nc, t.size, n))
    v = np.zeros_like(u)
    a = np.zeros_like(u)
    ok = np.zeros(nc, dtype=np.bool_)
    c = np.ascontiguousarray
    args = (c(batch.m, dtype=float), c(batch.C, dtype=float), c(batch.K, dtype=float), c(batch.Br, dtype=float),
            c(batch.ke, dtype=float), c(batch.kh, dtype=float), c(batch.Fy, dtype=float), c(batch.Bf, dtype=float),
            c(batch.Ff0, dtype=float), c(batch.laws, dtype=float), fdof, c(batch.springs, dtype=float), float(dt),
            c(P0, dtype=float),
            c(f, dtype=float), c(u0, dtype=float), c(up0, dtype=float), c(Ff_init, dtype=float), u, v, a, ok)
    workers = max(1, min(threads or len(available_cpus()), nc))
    edges = np.linspace(0, nc, workers + 1).astype(int)
    dims = kernel.sizes(n, batch.Br.shape[1], batch.Bf.shape[1])
    if workers == 1:
        _run_batch(dims, 0, nc, *args)
    else:
        list(_pool().map(lambda k: _run_batch(dims, edges[k], edges[k + 1], *args), range(workers)))
    return BatchResult(t, u, v, a, a if ug is None else a + ug[None, :, None], ok)


@nb.njit(nogil=True, cache=True)
def _sample_from(x, i0, w, ok, rows, dest):
    """dest[rows[r], level, s] = x[r] read at step i0[r] + w[r] + s (linear interpolation), for
    the rows r that ran (``ok``) and the first dest.shape[1] DOFs; x (nb, nt, n), dest
    (nc, n_levels, n_samples)."""
    for r in range(x.shape[0]):
        if not ok[r]:
            continue
        i, wk = i0[r], w[r]
        for s in range(dest.shape[2]):
            for level in range(dest.shape[1]):
                dest[rows[r], level, s] = (1 - wk) * x[r, i + s, level] + wk * x[r, i + s + 1, level]


@dataclass(frozen=True)
class ReleaseResponse:
    """Release tests of candidate buildings on the records' time axis (time 0 = slip onset).

    Attributes
    ----------
    u, v, a_abs : ndarray, shape (n_candidates, n_levels, n_samples)
        Displacement relative to the ground [m], velocity [m/s] and absolute acceleration
        [m/s²] of DOFs 0..n_levels−1 (base first); NaN rows for candidates whose MLF matrix D
        is not positive definite.
    ok : ndarray of bool, shape (n_candidates,)
    delay : ndarray, shape (n_candidates,)
        Slip onset of each candidate after the start of its release ramp [s].
    dt : float
        Sampling interval [s].
    """

    u: np.ndarray
    v: np.ndarray
    a_abs: np.ndarray
    ok: np.ndarray
    delay: np.ndarray
    dt: float


def _topology(asm) -> tuple:
    return (asm.n_dof, asm.rubber.B.tobytes(), asm.friction.B.tobytes(), asm.friction.laws.shape,
            asm.springs[:, 0].tobytes())


def simulate_release(buildings, release: Release, dt: float, n_samples: int, n_levels: int | None = None,
                     threads: int | None = None) -> ReleaseResponse:
    """Simulate the release test of every building and sample it from its slip onset.

    Buildings of one topology (DOFs, lumped device groups) run in one batched call; each is
    simulated from the start of the release ramp with time step ``dt`` [s] and read, by linear
    interpolation, at ``delay + k·dt`` for k < ``n_samples``, the processed records' samples.

    Parameters
    ----------
    buildings : sequence of Building
    release : Release
    dt : float
        Sampling interval of the records = time step of the simulation [s].
    n_samples : int
    n_levels : int, optional
        DOFs returned (the measured levels); default the first building's DOFs. Every building
        must have at least as many (an unobserved extra DOF, e.g. an appendage, is not returned).
    threads : int, optional
        Passed to :func:`simulate_batch`.
    """
    buildings = list(buildings)
    if not buildings:
        raise ModelError("simulate_release: no building")
    if not (isinstance(n_samples, (int, np.integer)) and n_samples >= 1):
        raise ConfigError(f"simulate_release: n_samples must be a positive integer, got {n_samples!r}")
    asms = [b.assemble() for b in buildings]
    n_levels = asms[0].n_dof if n_levels is None else int(n_levels)
    short = [k for k, a in enumerate(asms) if a.n_dof < n_levels]
    if short:
        raise ModelError(f"simulate_release: building {short[0]} has {asms[short[0]].n_dof} DOFs, "
                         f"fewer than the {n_levels} levels asked for")
    nc = len(buildings)
    out = tuple(np.full((nc, n_levels, n_samples), np.nan) for _ in range(3))
    ok = np.zeros(nc, dtype=bool)
    delay = np.zeros(nc)
    groups: dict[tuple, list[int]] = {}
    for k, a in enumerate(asms):
        groups.setdefault(_topology(a), []).append(k)
    for members in groups.values():
        batch = BatchModel.from_buildings([buildings[k] for k in members])
        F_s = batch.F_static
        P0 = release.pushed_state(batch.m.shape[1], batch.Br, batch.ke, batch.kh, batch.Fy, batch.Bf, F_s,
                                  batch.springs)[3]
        d = delay[members] = release.delay(P0.sum(axis=-1), F_s.sum(axis=-1))
        res = simulate_batch(batch, release, dt, (n_samples + 2) * dt + float(d.max()), threads)
        shift = d / dt
        i0 = np.floor(shift).astype(np.int64)
        rows = np.asarray(members, dtype=np.int64)
        for dest, x in zip(out, (res.u, res.v, res.a_abs)):
            _sample_from(x, i0, shift - i0, res.ok, rows, dest)
        ok[members] = res.ok
    return ReleaseResponse(*out, ok, delay, float(dt))

