"""Registry of per-step box-QP backends.

Every time step solves the normalised box QP

    minimise ½ xᵀ P x + qᵀ x   subject to  −1 ≤ x_k ≤ 1   (or x_k = 0 where U_k = 0),

with P = diag(U) D diag(U) constant over a simulation and q changing each step
(the unknowns are the dissipative forces as fractions of their largest capacity U;
the box changes with the step for speed-dependent friction).

A backend is a :class:`Backend`: a name, hbis's default options for it, and a
``setup(P, lb, ub, options)`` that returns a session whose
``solve(q, x0, lb, ub)`` returns ``(x, found)``.  The table :data:`BACKENDS` holds ``native`` (exact
active-set solver, :func:`hbis.engine.kernel.solve_box_native`) and every
installed :mod:`qpsolvers` backend; OSQP gets a session that keeps its
factorisation between steps and warm-starts (qpsolvers would rebuild the
solver at every call).  Unknown or uninstalled names raise
:class:`~hbis.errors.SolverNotFound` listing the available ones.
"""

from __future__ import annotations

import contextlib
import os
import sys
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Protocol

import numpy as np

from hbis.errors import SolverNotFound
from hbis.engine import kernel

__all__ = ["Backend", "BACKENDS", "ALIASES", "available_backends", "get_backend"]


class Session(Protocol):
    """A backend set up for one constant P and box."""

    def solve(self, q: np.ndarray, x0: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> tuple[np.ndarray, bool]: ...


@dataclass(frozen=True)
class Backend:
    """One registered per-step solver.

    Attributes
    ----------
    name : str
        Registry name, as in config files and ``--solver``.
    setup : callable
        ``setup(P, lb, ub, options) -> Session``.
    defaults : mapping
        Options hbis passes unless the config overrides them (tolerances tight
        enough for the cross-backend agreement that the tests check).
    exact : bool
        True for solvers whose answer has no iteration tolerance.
    check_tol : float
        Largest accepted KKT residual of an answer (fraction of capacity); the
        option ``check_tol`` overrides it.
    """

    name: str
    setup: Callable[..., Session]
    defaults: Mapping[str, Any] = field(default_factory=dict)
    exact: bool = False
    check_tol: float = 1e-4


class _NativeSession:
    def __init__(self, P, lb, ub, options):
        self.P = np.ascontiguousarray(P)
        self.act = np.zeros(P.shape[0], dtype=np.int64)
        self.mt = (0,) * P.shape[0]

    def solve(self, q, x0, lb, ub):
        x = np.zeros_like(q)
        viol = kernel.solve_box_native(self.mt, self.P, np.ascontiguousarray(q), self.act, x, lb, ub)
        return x, bool(viol <= 1e-9)


class _QpsolversSession:
    """Generic adapter: one :class:`qpsolvers.Problem`, its ``q`` updated per step."""

    def __init__(self, name, P, lb, ub, options):
        import qpsolvers
        import scipy.sparse as sp

        self.name = name
        self.options = dict(options)
        Pm = sp.csc_matrix(P) if name in qpsolvers.sparse_solvers and name not in qpsolvers.dense_solvers else P
        self.problem = qpsolvers.Problem(Pm, np.zeros(P.shape[0]), lb=lb, ub=ub)
        self._solve = qpsolvers.solve_problem

    def solve(self, q, x0, lb, ub):
        self.problem.q = q
        self.problem.lb, self.problem.ub = lb, ub
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol = self._solve(self.problem, solver=self.name, initvals=x0, **self.options)
        if not sol.found or sol.x is None:
            return np.full_like(q, np.nan), False
        return np.asarray(sol.x, dtype=float), True


@contextlib.contextmanager
def _quiet_stdout():
    """Silence C-level writes to stdout (OSQP prints polishing notes even when
    ``verbose`` is off)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


class _OsqpSession:
    """OSQP kept set up across steps: only q changes, warm-started from x0."""

    def __init__(self, P, lb, ub, options):
        import osqp
        import scipy.sparse as sp

        n = P.shape[0]
        self.solver = osqp.OSQP()
        self.solver.setup(P=sp.csc_matrix(np.triu(P)), q=np.zeros(n), A=sp.identity(n, format="csc"),
                          l=lb, u=ub, **dict(options))

    def solve(self, q, x0, lb, ub):
        self.solver.update(q=q, l=lb, u=ub)
        self.solver.warm_start(x=x0)
        with _quiet_stdout():
            res = self.solver.solve(raise_error=False)
        status = str(res.info.status).lower()
        ok = status in ("solved", "osqp_solved")
        return np.asarray(res.x, dtype=float), ok


class _DaqpSession:
    """DAQP called directly (qpsolvers' adapter adds its problem checks and
    conversions at every call); bounds given as simple bounds."""

    def __init__(self, P, lb, ub, options):
        import daqp
        from ctypes import c_int

        self._solve = daqp.solve
        self.P = np.ascontiguousarray(P, dtype=float)
        self.A = np.zeros((0, P.shape[0]))
        self.sense = np.zeros(P.shape[0], dtype=c_int)
        self.options = dict(options)

    def solve(self, q, x0, lb, ub):
        if self.options:
            x, _, flag, _ = self._solve(self.P, q, self.A, ub, lb, self.sense, **self.options)
        else:
            x, _, flag, _ = self._solve(self.P, q, self.A, ub, lb, self.sense)
        return x, flag >= 1


def _qpsolvers_backend(name: str, defaults: Mapping[str, Any]) -> Backend:
    return Backend(name, lambda P, lb, ub, options: _QpsolversSession(name, P, lb, ub, options), defaults,
                   exact=name in ("daqp", "quadprog"))


#: hbis's default options per qpsolvers backend: tight, polishing where available.
_DEFAULTS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-10, "eps_rel": 1e-10, "polishing": True, "max_iter": 200000,
             "verbose": False},
    "proxqp": {"eps_abs": 1e-10, "eps_rel": 0.0},
    "clarabel": {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12, "tol_ktratio": 1e-10},
    "piqp": {"eps_abs": 1e-12, "eps_rel": 1e-12, "eps_duality_gap_abs": 1e-12,
             "eps_duality_gap_rel": 1e-12},
    "highs": {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10,
              "output_flag": False},
    "daqp": {},
    "quadprog": {},
}

#: Other names accepted for a backend.
ALIASES = {"proxsuite": "proxqp"}


def _build_table() -> dict[str, Backend]:
    table = {"native": Backend("native", _NativeSession, {}, exact=True)}
    try:
        import qpsolvers
    except ImportError:  # pragma: no cover - qpsolvers is a hard dependency
        return table
    for name in qpsolvers.available_solvers:
        if name == "osqp":
            table[name] = Backend(name, _OsqpSession, _DEFAULTS["osqp"])
        elif name == "daqp":
            table[name] = Backend(name, _DaqpSession, _DEFAULTS["daqp"], exact=True)
        else:
            table[name] = _qpsolvers_backend(name, _DEFAULTS.get(name, {}))
    return table


#: name -> Backend, for every backend installed here.
BACKENDS: dict[str, Backend] = _build_table()


def available_backends() -> list[str]:
    """Names of the installed backends, ``native`` first."""
    return list(BACKENDS)


def get_backend(name: str) -> Backend:
    """Return the backend registered as ``name`` (or one of its aliases).

    Raises
    ------
    SolverNotFound
        If no installed backend has that name; the message lists the available
        ones and how to install the optional ones.
    """
    key = ALIASES.get(name, name)
    try:
        return BACKENDS[key]
    except KeyError:
        raise SolverNotFound(
            f"unknown or uninstalled solver {name!r}; available: {', '.join(available_backends())} "
            "(optional backends: pip install 'hbis[solvers]')"
        ) from None
