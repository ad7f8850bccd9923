"""Registry of per-step box-QP backends.

Every time step solves the normalised box QP

    minimise ½ xᵀ P x + qᵀ x   subject to  −1 ≤ x_k ≤ 1   (or x_k = 0 where U_k = 0),

with P = diag(U) D diag(U) constant over a simulation and q changing each step
(the unknowns are the dissipative forces as fractions of their largest capacity U,
dimensionless; the box changes with the step for speed-dependent friction).

A backend is one subclass of :class:`Backend`.  Its class attributes describe it
(``name``, hbis's ``defaults`` options, ``exact``, ``check_tol``, ``aliases``, the
``package`` that provides it, ``compiled``); ``setup(P, lb, ub, options)`` (by default
the constructor) returns a session, an instance, whose ``solve(q, x0, lb, ub)``
returns ``(x, found)``.  A backend with ``compiled = True`` is solved inside the
compiled time loop when it heads the chain (``native``:
:func:`hbis.engine.kernel.solve_box_native`); its session is used only when it
stands in a fallback chain behind a Python backend.

:data:`BACKENDS` maps the name of every backend installed here to its class:
``native`` first, then the installed :mod:`qpsolvers` solvers (OSQP and DAQP called
directly, the others through qpsolvers), then any others registered.  It is built
the first time it is read, so importing this module imports neither qpsolvers nor
the solvers.  Unknown or uninstalled names raise
:class:`~hbis.errors.SolverNotFound` listing the available ones.

Adding a backend takes one class and one call::

    from hbis.engine.backends import Backend, register_backend

    @register_backend
    class Mine(Backend):
        name = "mine"
        exact = True          # an answer with no iteration tolerance
        check_tol = 1e-8      # largest accepted KKT residual, fraction of capacity

        def __init__(self, P, lb, ub, options):
            ...               # factorise the constant P once

        def solve(self, q, x0, lb, ub):
            ...
            return x, True

after which ``hbis.simulate(config, solver="mine")`` and ``fallback = ["mine"]`` use
it.  A solver that qpsolvers knows needs only ``class X(QpsolversBackend): name = ...``
(with its ``defaults``).
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import sys
import threading
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar, Mapping

import numpy as np

from hbis.errors import SolverNotFound

__all__ = [
    "ALIASES",
    "BACKENDS",
    "Backend",
    "BackendInfo",
    "QpsolversBackend",
    "available_backends",
    "describe",
    "get_backend",
    "register_backend",
]


@dataclass(frozen=True)
class BackendInfo:
    """Description of an installed backend (what ``hbis solvers`` prints).

    Attributes
    ----------
    name : str
    exact : bool
        The answer has no iteration tolerance.
    compiled : bool
        Solved inside the compiled loop when it heads the chain.
    check_tol : float
        Largest accepted KKT residual, fraction of capacity (dimensionless).
    defaults : mapping
        hbis's default options for it.
    aliases : tuple of str
        Other names accepted for it.
    package : str or None
        Installed distribution that provides the solver (None if unknown).
    version : str or None
        Installed version of ``package`` (None if unknown).
    """

    name: str
    exact: bool
    compiled: bool
    check_tol: float
    defaults: Mapping[str, Any]
    aliases: tuple[str, ...]
    package: str | None
    version: str | None


class Backend:
    """A per-step box-QP solver: the class describes it, an instance is a session
    set up for one constant P (and the first box) of a simulation.

    Subclasses set the class attributes and implement ``__init__(P, lb, ub, options)``
    (or override :meth:`setup`) and :meth:`solve`; :func:`register_backend` adds them
    to the registry.

    Attributes
    ----------
    name : str
        Registry name, as in config files and ``--solver``.
    defaults : mapping
        Options hbis passes unless the config overrides them (tolerances tight
        enough for the cross-backend agreement that the tests check).
    exact : bool
        True for solvers whose answer has no iteration tolerance.
    check_tol : float
        Largest accepted KKT residual of an answer (fraction of capacity); the
        option ``check_tol`` overrides it.
    aliases : tuple of str
        Other names accepted by :func:`get_backend`.
    package : str or None
        Distribution providing the solver, for the version ``hbis solvers`` reports.
    compiled : bool
        The compiled loop's own solver (``native`` only): when it heads the chain the
        loop solves every step itself (no Python call per step) and its session is not
        set up.
    """

    name: ClassVar[str] = ""
    defaults: ClassVar[Mapping[str, Any]] = MappingProxyType({})
    exact: ClassVar[bool] = False
    check_tol: ClassVar[float] = 1e-4
    aliases: ClassVar[tuple[str, ...]] = ()
    package: ClassVar[str | None] = None
    compiled: ClassVar[bool] = False

    def __init__(self, P: np.ndarray, lb: np.ndarray, ub: np.ndarray, options: Mapping[str, Any]):
        pass

    @classmethod
    def setup(cls, P: np.ndarray, lb: np.ndarray, ub: np.ndarray, options: Mapping[str, Any]) -> Backend:
        """A session for the constant matrix ``P`` (m, m), the box ``lb``, ``ub`` of the
        first step and the merged options (without ``check_tol``)."""
        return cls(P, lb, ub, options)

    @classmethod
    def available(cls) -> bool:
        """Whether the solver can run here (its package is installed)."""
        return True

    def solve(self, q: np.ndarray, x0: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> tuple[np.ndarray, bool]:
        """``(x, found)``: the minimiser for the linear term ``q`` and the box ``lb``, ``ub``
        (all (m,), dimensionless), warm-started from ``x0``.  Must not modify ``q`` or ``x0``."""
        raise NotImplementedError


def _version(package: str | None) -> str | None:
    if package is None:
        return None
    from importlib import metadata

    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def describe(backend: type[Backend] | str) -> BackendInfo:
    """The :class:`BackendInfo` of a backend class or registered name."""
    cls = get_backend(backend) if isinstance(backend, str) else backend
    return BackendInfo(cls.name, bool(cls.exact), bool(cls.compiled), float(cls.check_tol), dict(cls.defaults),
                       tuple(cls.aliases), cls.package, _version(cls.package))


def _importable(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


class NativeBackend(Backend):
    """hbis's exact active-set solver (:func:`hbis.engine.kernel.solve_box_native`);
    run inside the compiled loop, this session only serves fallback chains."""

    name = "native"
    exact = True
    compiled = True
    package = "hbis"

    def __init__(self, P, lb, ub, options):
        from hbis.engine import kernel

        self._solve_box = kernel.solve_box_native
        self.P = np.ascontiguousarray(P)
        self.act = np.zeros(P.shape[0], dtype=np.int64)
        self.mt = (0,) * P.shape[0]

    def solve(self, q, x0, lb, ub):
        x = np.zeros_like(q)
        viol = self._solve_box(self.mt, self.P, np.ascontiguousarray(q), self.act, x, lb, ub)
        return x, bool(viol <= 1e-9)


class QpsolversBackend(Backend):
    """A solver called through :func:`qpsolvers.solve_problem`: one
    :class:`qpsolvers.Problem` whose ``q`` and box are replaced at each step
    (P converted to CSC once for the solvers that take sparse matrices only)."""

    #: Pass ``x0`` as ``initvals`` (False for solvers that ignore it, where qpsolvers warns).
    warm_start: ClassVar[bool] = True

    @classmethod
    def available(cls) -> bool:
        try:
            import qpsolvers
        except ImportError:  # pragma: no cover - qpsolvers is a hard dependency
            return False
        return cls.name in qpsolvers.available_solvers

    def __init__(self, P, lb, ub, options):
        import qpsolvers

        name = self.name
        self.options = dict(options)
        if name in qpsolvers.sparse_solvers and name not in qpsolvers.dense_solvers:
            import scipy.sparse as sp

            Pm = sp.csc_matrix(P)
        else:
            Pm = P
        self.problem = qpsolvers.Problem(Pm, np.zeros(P.shape[0]), lb=lb, ub=ub)
        self._solve = qpsolvers.solve_problem

    def solve(self, q, x0, lb, ub):
        self.problem.q = q
        self.problem.lb, self.problem.ub = lb, ub
        sol = self._solve(self.problem, solver=self.name, initvals=x0 if self.warm_start else None, **self.options)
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


class OsqpBackend(Backend):
    """OSQP kept set up across steps: only q and the box change, warm-started from x0
    (qpsolvers would rebuild the solver at every call)."""

    name = "osqp"
    package = "osqp"
    defaults = {"eps_abs": 1e-10, "eps_rel": 1e-10, "polishing": True, "max_iter": 200000, "verbose": False}

    @classmethod
    def available(cls) -> bool:
        return _importable("osqp")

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


class DaqpBackend(Backend):
    """DAQP called directly (qpsolvers' adapter adds its problem checks and
    conversions at every call); bounds given as simple bounds."""

    name = "daqp"
    package = "daqp"
    exact = True

    @classmethod
    def available(cls) -> bool:
        return _importable("daqp")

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


class ProxqpBackend(QpsolversBackend):
    """ProxQP (proxsuite) through qpsolvers."""

    name = "proxqp"
    package = "proxsuite"
    aliases = ("proxsuite",)
    defaults = {"eps_abs": 1e-10, "eps_rel": 0.0}


class ClarabelBackend(QpsolversBackend):
    """Clarabel (interior point) through qpsolvers."""

    name = "clarabel"
    package = "clarabel"
    defaults = {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12, "tol_ktratio": 1e-10}


class PiqpBackend(QpsolversBackend):
    """PIQP (proximal interior point) through qpsolvers."""

    name = "piqp"
    package = "piqp"
    defaults = {"eps_abs": 1e-12, "eps_rel": 1e-12, "eps_duality_gap_abs": 1e-12, "eps_duality_gap_rel": 1e-12}


class HighsBackend(QpsolversBackend):
    """HiGHS through qpsolvers; it takes no warm start."""

    name = "highs"
    package = "highspy"
    warm_start = False
    defaults = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10, "output_flag": False}


class QuadprogBackend(QpsolversBackend):
    """quadprog (Goldfarb–Idnani dual active set) through qpsolvers."""

    name = "quadprog"
    package = "quadprog"
    exact = True


#: Other names accepted for a backend (alias -> name).
ALIASES: dict[str, str] = {}

#: Registered backend classes (name -> class), installed or not, in registration order.
_CLASSES: dict[str, type[Backend]] = {}

#: The installed ones, in the order of :data:`BACKENDS`; filled on first use.
_TABLE: dict[str, type[Backend]] = {}
_BUILT = False
_LOCK = threading.RLock()


def register_backend(cls: type[Backend], *, replace: bool = False) -> type[Backend]:
    """Add the backend class ``cls`` to the registry and return it (usable as a decorator).

    ``cls`` must subclass :class:`Backend` and set ``name``.  Its ``defaults`` are
    frozen.  It joins :data:`BACKENDS` if its :meth:`~Backend.available` says so.

    Raises
    ------
    ValueError
        If the name or an alias is taken (unless ``replace``), or the description is invalid.
    """
    if not (isinstance(cls, type) and issubclass(cls, Backend)):
        raise TypeError(f"a backend must be a subclass of hbis.engine.backends.Backend, got {cls!r}")
    name = cls.name
    if not isinstance(name, str) or not name:
        raise ValueError(f"backend class {cls.__qualname__} sets no name")
    if not (np.isfinite(cls.check_tol) and cls.check_tol > 0):
        raise ValueError(f"backend {name!r}: check_tol must be a positive number, got {cls.check_tol!r}")
    if cls.compiled and any(c.compiled and c.name != name for c in _CLASSES.values()):
        raise ValueError(f"backend {name!r}: only the compiled loop's own solver (native) can set compiled")
    with _LOCK:
        taken = set(_CLASSES) | set(ALIASES)
        if not replace:
            clash = [n for n in (name, *cls.aliases) if n in taken]
            if clash:
                raise ValueError(f"backend {name!r}: name {clash[0]!r} is already registered")
        cls.defaults = MappingProxyType(dict(cls.defaults))
        cls.aliases = tuple(cls.aliases)
        _CLASSES[name] = cls
        for alias in cls.aliases:
            ALIASES[alias] = name
        if _BUILT:
            if cls.available():
                _TABLE[name] = cls
            else:
                _TABLE.pop(name, None)
    return cls


for _cls in (NativeBackend, OsqpBackend, DaqpBackend, ProxqpBackend, ClarabelBackend, PiqpBackend,
             HighsBackend, QuadprogBackend):
    register_backend(_cls)
del _cls


def _qpsolvers_names() -> list[str]:
    try:
        import qpsolvers
    except ImportError:  # pragma: no cover - qpsolvers is a hard dependency
        return []
    return list(qpsolvers.available_solvers)


def _table() -> dict[str, type[Backend]]:
    """:data:`BACKENDS`, built on the first call: ``native``, the installed qpsolvers
    solvers in qpsolvers' order (a registered class where there is one, else a plain
    :class:`QpsolversBackend`), then the other installed registered classes."""
    global _BUILT
    if _BUILT:
        return _TABLE
    with _LOCK:
        if _BUILT:
            return _TABLE
        table = {"native": _CLASSES["native"]}
        for name in _qpsolvers_names():
            cls = _CLASSES.get(name)
            if cls is None:
                cls = type(f"Qpsolvers_{name}", (QpsolversBackend,),
                           {"name": name, "__doc__": f"{name} through qpsolvers, with its own default options."})
            if cls.available():
                table[name] = cls
        for name, cls in _CLASSES.items():
            if name not in table and cls.available():
                table[name] = cls
        _TABLE.update(table)
        _BUILT = True
    return _TABLE


def __getattr__(name: str):
    if name == "BACKENDS":
        table = _table()
        globals()["BACKENDS"] = table
        return table
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: BACKENDS : dict[str, type[Backend]] — name -> class, for every backend installed here
#: (module attribute built on first read, see :func:`_table`).


def available_backends() -> list[str]:
    """Names of the installed backends, ``native`` first."""
    return list(_table())


def get_backend(name: str) -> type[Backend]:
    """Return the backend class registered as ``name`` (or one of its aliases).

    Before :data:`BACKENDS` has been built, an installed registered backend is
    returned without building it, so that a native simulation imports no QP solver.

    Raises
    ------
    SolverNotFound
        If no installed backend has that name; the message lists the available
        ones and how to install the optional ones.
    """
    key = ALIASES.get(name, name)
    if not _BUILT:
        cls = _CLASSES.get(key)
        if cls is not None and cls.available():
            return cls
    try:
        return _table()[key]
    except KeyError:
        raise SolverNotFound(
            f"unknown or uninstalled solver {name!r}; available: {', '.join(available_backends())} "
            "(optional backends: pip install 'hbis[solvers]')"
        ) from None
