"""CMA-ES driver: bounded search, IPOP restarts, Dask evaluation, checkpoints (Sec 3.1, 3.4.1).

The driver sees the problem only through a batched callable

    evaluate(X: ndarray (n_candidates, n_params)) -> ndarray (n_candidates,)

that returns the fitness of every row of ``X`` (physical units, always inside the bounds).
A vectorised simulator, an analytic function or a Dask map can sit behind it.

Design choices
--------------
* **Normalised coordinates.** CMA-ES searches ``z ∈ [0, 1]^n`` with
  ``x = lower + z (upper − lower)``, so one step size fits parameters that differ by orders of
  magnitude (m ≈ 2400 t next to μ ≈ 0.01).
* **Bounds by pycma's** :class:`cma.BoundTransform`. The strategy samples genotypes; the
  driver maps the whole batch through the transform at once (flattened: the map acts per
  coordinate and is the same for every coordinate of the unit box) and tells pycma the
  genotypes, which is what pycma's own boundary handler does one candidate at a time, at a
  cost per candidate above that of a stage-1 simulation (docs/identification.md). pycma also
  caps each coordinate's standard deviation at ``maxstd_boundrange`` (1/3) of its bound range
  when it has bounds; the driver
  passes that cap as ``maxstd``, and the runs then equal pycma's bounded runs to the last bit
  (tested). Every candidate handed to ``evaluate``
  lies inside the box (a simulator never sees a negative mass or a friction coefficient above
  its bound), and the fitness is not distorted by a penalty whose weight must adapt; the
  transform is the identity in the interior and quadratic near a bound, so optima *on* a bound
  (Table 3.3: m and k1 of tests 10, 09, 06) are still reached and then reported by
  ``IdentificationResult.on_bound``. :class:`cma.BoundPenalty` would evaluate the repaired point
  and add a penalty, i.e. the same evaluations plus a tuning-sensitive term.
* **IPOP restarts** (Sec 3.4.1: 10 runs, population doubled at each): run ``r`` starts from the
  same ``x0`` and ``sigma0`` with ``popsize0 · 2**r`` and a seed derived from the base seed by
  :class:`numpy.random.SeedSequence`. The runs are independent, so all of them advance together,
  one generation per step: the candidates of all active runs form one batch, which is what makes
  a Dask map or a vectorised simulator efficient, and the result does not depend on how the
  batch is split.
* **Reproducibility.** Each run draws its samples from its own
  :class:`numpy.random.RandomState`, seeded with the run's seed and handed to pycma as its
  ``randn`` option (pycma's own ``seed`` option only seeds NumPy's *global* generator, which
  the runs would share with each other and with the caller, and which a pickled strategy does
  not carry). The generator is part of the strategy object, so a checkpoint restores it exactly.
* **Checkpoints.** After every generation the strategies (pycma objects pickle), their
  generator states and the finished runs are pickled to the checkpoint file (written to a
  temporary file and moved in place with :func:`os.replace`). Started again with the same
  arguments and checkpoint path, :func:`minimize` resumes from the last generation and ends with
  exactly the result of an uninterrupted run; with different arguments it refuses.
* pycma is always given its generator (above), ``verbose=-9``, ``verb_log=0`` and ``verb_disp=0``: it writes
  nothing to the working directory and prints nothing.
* **pycma is imported when a search starts**, not with this module: ``import cma`` imports
  ``matplotlib.pyplot`` (through ``cma.s``), with its global figure state and import time;
  importing the identification (its spaces, results, reports, the CLI) must not bring it in.
* **Dask chunks.** A batch is split into one chunk per Dask *thread* (the threaded scheduler's
  thread count, or the sum of the cluster's ``nthreads``), so a worker with several threads
  evaluates several chunks at once; the split changes nothing in the result.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import math
import os
import pickle
import sys
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hbis.errors import ConfigError, HbisError
from hbis.identify.stats import Repeatability, repeatability

if TYPE_CHECKING:  # pycma is imported by the functions that run a search (it imports pyplot)
    import cma

__all__ = [
    "ParameterSpace",
    "RunResult",
    "IdentificationResult",
    "minimize",
    "ipop_seeds",
    "default_popsize",
]

log = logging.getLogger(__name__)

Evaluate = Callable[[np.ndarray], np.ndarray]

#: pycma options the driver sets itself; passing them in ``options`` is an error.
_RESERVED_OPTIONS = frozenset(
    {"bounds", "BoundaryHandler", "seed", "popsize", "verbose", "verb_log", "verb_disp",
     "verb_filenameprefix", "CMA_stds", "randn"}
)
#: A fitted value closer to a bound than this fraction of the range is "on the bound".
ON_BOUND_FRACTION = 1e-3
_CHECKPOINT_VERSION = 3


def _as_tuple(name: str, values: Any, n: int | None) -> tuple[float, ...]:
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    if arr.ndim != 1 or (n is not None and arr.size != n):
        raise ConfigError(f"ParameterSpace: {name} has {arr.size} entries, expected {n}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class ParameterSpace:
    """Bounded search space of an identification problem.

    Parameters
    ----------
    names : sequence of str
        Parameter names (unique), e.g. ``("m", "k0", "k1", "Q", "mu", "zeta")``.
    x0 : sequence of float
        Start point, physical units, inside the bounds.
    lower, upper : sequence of float
        Bounds, finite, ``lower < upper`` for every parameter.
    sigma0 : float or sequence of float
        Initial step size **relative to the bound range**: 0.25 means a standard deviation of a
        quarter of ``upper − lower`` (the search runs in coordinates normalised to [0, 1]).
        One value for all parameters or one per parameter, each in (0, 1].
    units : sequence of str, optional
        Unit of every parameter (for reports), e.g. ``("t", "kN/m", ...)``; "" if not given.
    log_scale : sequence of bool, optional
        Search these parameters in log coordinates (``lower > 0`` required): for parameters
        whose range spans decades, e.g. modal periods from 0.02 to 1 s, so that a relative
        step means the same everywhere in the range. ``sigma0`` and the on-bound test then refer
        to the log range.

    Raises
    ------
    ConfigError
        Lengths differ, a value is not finite, ``lower >= upper``, ``x0`` outside its bounds,
        ``sigma0`` outside (0, 1], a log-scaled parameter with ``lower <= 0``, or a name repeats;
        the message names the parameter.
    """

    names: tuple[str, ...]
    x0: tuple[float, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    sigma0: float | tuple[float, ...] = 0.25
    units: tuple[str, ...] = field(default=())
    log_scale: tuple[bool, ...] = field(default=())

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.names)
        n = len(names)
        if n == 0:
            raise ConfigError("ParameterSpace: no parameters")
        if len(set(names)) != n:
            raise ConfigError(f"ParameterSpace: repeated parameter names in {names}")
        x0 = _as_tuple("x0", self.x0, n)
        lower = _as_tuple("lower", self.lower, n)
        upper = _as_tuple("upper", self.upper, n)
        sigma = self.sigma0
        sigma0: float | tuple[float, ...] = (
            float(sigma) if np.ndim(sigma) == 0 else _as_tuple("sigma0", sigma, n)
        )
        units = tuple(str(u) for u in self.units) if self.units else ("",) * n
        if len(units) != n:
            raise ConfigError(f"ParameterSpace: units has {len(units)} entries, expected {n}")
        log_scale = tuple(bool(v) for v in self.log_scale) if len(self.log_scale) else (False,) * n
        if len(log_scale) != n:
            raise ConfigError(f"ParameterSpace: log_scale has {len(log_scale)} entries, expected {n}")
        sig = np.broadcast_to(np.asarray(sigma0, dtype=float), (n,))
        for i, name in enumerate(names):
            lo, hi, x, s = lower[i], upper[i], x0[i], sig[i]
            if not all(math.isfinite(v) for v in (lo, hi, x, s)):
                raise ConfigError(
                    f"parameter {name!r}: x0={x}, lower={lo}, upper={hi}, sigma0={s} must all be finite"
                )
            if not lo < hi:
                raise ConfigError(f"parameter {name!r}: lower bound {lo} is not below upper bound {hi}")
            if log_scale[i] and not lo > 0:
                raise ConfigError(f"parameter {name!r}: log-scaled, so its lower bound {lo} must be > 0")
            if not lo <= x <= hi:
                raise ConfigError(f"parameter {name!r}: start point {x} is outside its bounds [{lo}, {hi}]")
            if not 0 < s <= 1:
                raise ConfigError(
                    f"parameter {name!r}: sigma0 {s} must be in (0, 1] (a fraction of the bound range)"
                )
        for attr, value in (("names", names), ("x0", x0), ("lower", lower), ("upper", upper),
                            ("sigma0", sigma0), ("units", units), ("log_scale", log_scale)):
            object.__setattr__(self, attr, value)

    @property
    def n(self) -> int:
        """Number of parameters."""
        return len(self.names)

    @property
    def span(self) -> np.ndarray:
        """Bound range ``upper − lower`` of every parameter."""
        return np.asarray(self.upper) - np.asarray(self.lower)

    def index(self, name: str) -> int:
        """Position of parameter ``name``; ConfigError if absent."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ConfigError(f"no parameter {name!r} in {self.names}") from None

    def _coords(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        log = np.asarray(self.log_scale)
        lo = np.where(log, np.log(np.where(log, self.lower, 1.0)), self.lower)
        hi = np.where(log, np.log(np.where(log, self.upper, 1.0)), self.upper)
        return log, lo, hi - lo

    def to_unit(self, x: np.ndarray) -> np.ndarray:
        """Physical values → normalised coordinates in [0, 1] (log coordinates where asked)."""
        log, lo, width = self._coords()
        x = np.asarray(x, dtype=float)
        return (np.where(log, np.log(np.where(log, x, 1.0)), x) - lo) / width

    def from_unit(self, z: np.ndarray) -> np.ndarray:
        """Normalised coordinates → physical values."""
        log, lo, width = self._coords()
        y = lo + np.asarray(z, dtype=float) * width
        x = np.where(log, np.exp(np.where(log, y, 0.0)), y)
        return np.where(log, np.clip(x, self.lower, self.upper), x)

    def on_bound(self, x: np.ndarray, fraction: float = ON_BOUND_FRACTION) -> tuple[str | None, ...]:
        """``"lower"``/``"upper"`` for every value of ``x`` within ``fraction`` of the (log) range of a bound."""
        z = self.to_unit(x)
        return tuple("lower" if zi <= fraction else "upper" if zi >= 1 - fraction else None for zi in z)


@dataclass(frozen=True)
class RunResult:
    """One CMA-ES run of an IPOP sequence.

    Attributes
    ----------
    x : tuple of float
        Best evaluated solution of the run, physical units.
    f : float
        Its fitness.
    evaluations, iterations : int
        Fitness evaluations and generations used.
    stop : tuple of str
        pycma's termination reasons (keys of ``es.stop()``, e.g. ``"tolfun"``).
    popsize : int
    seed : int
    """

    x: tuple[float, ...]
    f: float
    evaluations: int
    iterations: int
    stop: tuple[str, ...]
    popsize: int
    seed: int


@dataclass(frozen=True)
class IdentificationResult:
    """Result of :func:`minimize`: the best of all runs and what the runs say about it.

    Attributes
    ----------
    space : ParameterSpace
    best_x : tuple of float
        Best solution over all runs, physical units.
    best_f : float
    runs : tuple of RunResult
        Every run, in IPOP order (population doubling).
    repeat : Repeatability
        ``str(repeat)`` is the "k/n" of Tables 3.3 / 3.6; ``repeat.k_x`` and ``repeat.k_f`` give the
        counts judged on the parameters and on the fitness alone.
    on_bound : tuple of (str or None)
        Per parameter, ``"lower"``/``"upper"`` if ``best_x`` ends within 0.1 % of the bound range of
        that bound: such a value is limited by the search space, not identified.
    """

    space: ParameterSpace
    best_x: tuple[float, ...]
    best_f: float
    runs: tuple[RunResult, ...]
    repeat: Repeatability
    on_bound: tuple[str | None, ...]

    @property
    def best(self) -> dict[str, float]:
        """``{name: value}`` of the best solution."""
        return dict(zip(self.space.names, self.best_x))

    @property
    def bound_hits(self) -> dict[str, str]:
        """``{name: "lower"|"upper"}`` of the parameters that ended on a bound."""
        return {n: b for n, b in zip(self.space.names, self.on_bound) if b is not None}

    @property
    def evaluations(self) -> int:
        """Total fitness evaluations of all runs."""
        return sum(r.evaluations for r in self.runs)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary: best parameters, ``error`` (best fitness), ``repeat`` "k/n",
        the parameter-only and fitness-only counts, bound hits, and every run."""
        names = self.space.names
        return {
            "parameters": self.best,
            "units": dict(zip(names, self.space.units)),
            "error": self.best_f,
            "repeat": str(self.repeat),
            "repeat_parameters": f"{self.repeat.k_x}/{self.repeat.n}",
            "repeat_fitness": f"{self.repeat.k_f}/{self.repeat.n}",
            "on_bound": self.bound_hits,
            "evaluations": self.evaluations,
            "runs": [
                {"parameters": dict(zip(names, r.x)), "error": r.f, "evaluations": r.evaluations,
                 "iterations": r.iterations, "stop": list(r.stop), "popsize": r.popsize, "seed": r.seed}
                for r in self.runs
            ],
        }


def default_popsize(n: int) -> int:
    """pycma's default population size ``4 + floor(3 ln n)``."""
    return 4 + int(3 * math.log(n))


def ipop_seeds(seed: int, runs: int) -> tuple[int, ...]:
    """Seeds of the ``runs`` IPOP runs, derived deterministically from ``seed``."""
    states = [np.random.SeedSequence([int(seed), r]).generate_state(1, np.uint32)[0] for r in range(runs)]
    return tuple(int(s) % (2**31 - 2) + 1 for s in states)


@dataclass
class _Run:
    """Mutable state of an active run (lives only inside :func:`minimize` and its checkpoint)."""

    popsize: int
    seed: int
    es: cma.CMAEvolutionStrategy
    order: int  # place among the runs: the IPOP runs by population, then the extra starts


@dataclass
class _State:
    signature: str
    active: list[_Run]
    finished: list[tuple[int, RunResult]]  # (order, result)
    generation: int = 0


def _signature(space: ParameterSpace, runs: int, seed: int, popsize: int, options: Mapping,
               starts: tuple[ParameterSpace, ...]) -> str:
    text = repr((_CHECKPOINT_VERSION, space, runs, seed, popsize, sorted(options.items(), key=str), starts))
    return hashlib.sha256(text.encode()).hexdigest()


def _new_run(space: ParameterSpace, popsize: int, seed: int, options: Mapping, order: int) -> _Run:
    import cma

    sig = np.broadcast_to(np.asarray(space.sigma0, dtype=float), (space.n,))
    opts = {
        **options,
        # what pycma's bound handling adds beyond the transform: the std of a coordinate is
        # capped at maxstd_boundrange (default 1/3) of its bound range, here the unit box
        "maxstd": options.get("maxstd", options.get("maxstd_boundrange", 1 / 3)),
        "popsize": popsize,
        "seed": np.nan,  # pycma: do not touch the global generator
        "randn": np.random.RandomState(seed).randn,
        "verbose": -9,
        "verb_log": 0,
        "verb_disp": 0,
        "CMA_stds": (sig / sig.max()).tolist(),
    }
    x0 = cma.BoundTransform([0.0, 1.0]).inverse(space.to_unit(space.x0))
    es = cma.CMAEvolutionStrategy(np.asarray(x0, dtype=float).tolist(), float(sig.max()), opts)
    return _Run(popsize=popsize, seed=seed, es=es, order=order)


def _finish(run: _Run, space: ParameterSpace) -> RunResult:
    res = run.es.result
    return RunResult(
        x=tuple(space.from_unit(_unit_box(np.asarray(res.xbest, dtype=float))).tolist()),
        f=float(res.fbest),
        evaluations=int(res.evaluations),
        iterations=int(res.iterations),
        stop=tuple(str(k) for k in run.es.stop()),
        popsize=run.popsize,
        seed=run.seed,
    )


def _save(path: Path, state: _State) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            pickle.dump(state, fh, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _load(path: Path, signature: str) -> _State | None:
    if not path.exists():
        return None
    try:
        with path.open("rb") as fh:
            state = pickle.load(fh)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError) as exc:
        raise ConfigError(f"checkpoint {path}: cannot be read ({exc}); delete it to start afresh") from exc
    if not isinstance(state, _State) or state.signature != signature:
        raise ConfigError(
            f"checkpoint {path} was written by an identification with other arguments "
            "(space, runs, seed, popsize or options); delete it or choose another path"
        )
    return state


def _apply(fn: Evaluate, X: np.ndarray) -> np.ndarray:
    return np.asarray(fn(X), dtype=float)


def _local_threads() -> int:
    """Threads of Dask's threaded scheduler: the ``num_workers`` of the Dask config, else
    Dask's CPU count (which honours the CPU affinity and cgroup quota of this process)."""
    import dask
    from dask.system import CPU_COUNT

    return max(1, int(dask.config.get("num_workers", None) or CPU_COUNT))


class _Evaluator:
    """Evaluate a batch in-process, on Dask's threaded scheduler, or on a Dask cluster, in one
    chunk per Dask thread."""

    def __init__(self, evaluate: Evaluate, scheduler: Any):
        self._evaluate = evaluate
        self._scheduler = scheduler
        self._client = None
        self._own: list = []
        self._remote = None
        self._n_threads = 1

    def __enter__(self) -> _Evaluator:
        sched = self._scheduler
        if sched is None or sched == "sync":
            return self
        if sched == "local":
            self._n_threads = _local_threads()
            return self
        from dask.distributed import Client, LocalCluster

        if isinstance(sched, Client):
            self._client = sched
        elif sched == "processes":
            # No dashboard, and the HTTP endpoint that distributed's scheduler serves regardless
            # on an ephemeral loopback port: by default (dashboard_address=None included) it binds
            # 8787 on every interface, a port another identification, a notebook or another
            # user's cluster may hold (then it warns and moves), and nobody looks at it here.
            cluster = LocalCluster(n_workers=_local_threads(), threads_per_worker=1, processes=True,
                                   dashboard_address=None,
                                   scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
            self._client = Client(cluster)
            self._own = [self._client, cluster]
        elif isinstance(sched, str):
            try:
                self._client = Client(sched)
            except OSError as exc:
                raise ConfigError(f"scheduler {sched!r}: cannot connect ({exc})") from exc
            self._own = [self._client]
        else:
            raise ConfigError(
                f"scheduler must be 'local', 'processes', 'sync', None, an address or a dask Client; got {sched!r}"
            )
        self._n_threads = max(1, sum(self._client.nthreads().values()))
        self._remote = self._client.scatter(self._evaluate, broadcast=True)
        return self

    def __exit__(self, *exc: object) -> None:
        for obj in self._own:
            obj.close()

    @property
    def n_threads(self) -> int:
        """Number of chunks a batch is split into (Dask threads; 1 when serial)."""
        return self._n_threads

    def __call__(self, X: np.ndarray) -> np.ndarray:
        if self._n_threads == 1 and self._client is None:
            return _apply(self._evaluate, X)
        chunks = [c for c in np.array_split(X, min(self._n_threads, len(X))) if len(c)]
        if self._client is None:
            import dask

            parts = dask.compute(*[dask.delayed(_apply)(self._evaluate, c) for c in chunks],
                                 scheduler="threads", num_workers=self._n_threads)
            return np.concatenate(parts)
        futures = self._client.map(_apply, [self._remote] * len(chunks), chunks, pure=False)
        return np.concatenate(self._client.gather(futures))


def _checked(F: np.ndarray, n: int) -> np.ndarray:
    F = np.asarray(F, dtype=float)
    if F.shape != (n,):
        raise ConfigError(f"evaluate returned shape {F.shape} for a batch of {n} candidates; expected ({n},)")
    bad = np.flatnonzero(~np.isfinite(F))
    if bad.size:
        raise HbisError(
            f"evaluate returned a non-finite fitness ({F[bad[0]]}) for candidate {bad[0]} of the batch; "
            "the fitness must be finite everywhere inside the bounds (penalise, don't return nan)"
        )
    return F


def _progress_bar(enabled: bool | None):
    from tqdm.auto import tqdm

    if enabled is None:
        enabled = sys.stderr.isatty()
    return tqdm(total=None, unit="eval", desc="CMA-ES", disable=not enabled, leave=False)


@functools.lru_cache(maxsize=64)
def _box_transform(size: int) -> cma.BoundTransform:
    """pycma's transform of the unit box, set up for vectors of ``size`` (its set-up is a Python
    loop over the coordinates, so it is kept per batch size)."""
    import cma

    tf = cma.BoundTransform([0.0, 1.0])
    tf.repair(np.full(size, 0.5))
    return tf


def _unit_box(Z: np.ndarray) -> np.ndarray:
    """Genotypes → points of the unit box by pycma's BoundTransform map, all rows at once."""
    return np.asarray(_box_transform(Z.size).repair(Z.ravel().copy())).reshape(Z.shape)


def _generation(state: _State, evaluator: _Evaluator, space: ParameterSpace) -> int:
    """Advance every active run by one generation on one batch; returns the evaluations used."""
    batches = [np.asarray(run.es.ask()) for run in state.active]
    Z = np.concatenate(batches)
    F = _checked(evaluator(space.from_unit(_unit_box(Z))), len(Z))
    still, start = [], 0
    for run, Zr in zip(state.active, batches):
        run.es.tell(Zr, F[start:start + len(Zr)])
        start += len(Zr)
        if run.es.stop():
            state.finished.append((run.order, _finish(run, space)))
        else:
            still.append(run)
    state.active = still
    state.generation += 1
    return len(Z)


def minimize(
    evaluate: Evaluate,
    space: ParameterSpace,
    *,
    runs: int = 10,
    seed: int = 1,
    popsize: int | None = None,
    options: Mapping[str, Any] | None = None,
    scheduler: Any = "local",
    checkpoint: str | os.PathLike | None = None,
    progress: bool | None = None,
    tol_x: float = 0.005,
    tol_f: float = 0.01,
    starts: Sequence[ParameterSpace] = (),
) -> IdentificationResult:
    """Minimise ``evaluate`` over ``space`` with IPOP-CMA-ES (Sec 3.1, 3.4.1).

    Parameters
    ----------
    evaluate : callable
        ``evaluate(X) -> f`` with ``X`` of shape (n_candidates, n_params) in physical units and
        ``f`` of shape (n_candidates,), finite. With a Dask scheduler it must be picklable
        (cloudpickle: closures and lambdas are fine); it is shipped once to every worker.
    space : ParameterSpace
    runs : int
        Number of independent runs; run ``r`` uses population ``popsize · 2**r`` (IPOP).
    seed : int
        Base seed; the runs' seeds are :func:`ipop_seeds` ``(seed, runs)``.
    popsize : int, optional
        Population of the first run; pycma's default ``4 + ⌊3 ln n⌋`` if not given.
    options : mapping, optional
        Further pycma options (``maxiter``, ``maxfevals``, ``tolfun``, ``tolx``, ...), passed through
        unchanged. The driver's own (bounds, seed, popsize, verbosity, CMA_stds) are refused.
    scheduler : {"local", "processes", "sync", None} or str or dask.distributed.Client
        ``"local"`` (default): Dask's threaded scheduler, one chunk of the batch per thread
        (Dask's ``num_workers`` setting, else the usable cores), in this process — no start-up
        and far less overhead per generation than a LocalCluster (timings:
        docs/identification.md), parallel when ``evaluate`` releases the GIL as the compiled
        simulators do; ``"processes"`` starts a :class:`dask.distributed.LocalCluster` with one
        single-threaded worker process per core, without a dashboard (its scheduler's HTTP
        endpoint on an ephemeral loopback port, not 8787), for the duration of the call (for an
        ``evaluate`` that holds the GIL); an address string connects to an existing scheduler;
        a Client is used as is — on a cluster the batch is split into one chunk per worker
        thread; ``None`` or ``"sync"`` evaluates in this process, serially.
    checkpoint : path, optional
        Pickle the state here after every generation and resume from it when it exists.
    progress : bool, optional
        Show a tqdm progress bar; by default only when stderr is a terminal.
    tol_x, tol_f : float
        Repeatability tolerances (see :func:`hbis.identify.stats.repeatability`).
    starts : sequence of ParameterSpace, optional
        Further runs, one per space: the parameters and bounds of ``space`` with their own start
        point and steps, at the first run's population and seed. Every run advances in the same
        batches, so a few short runs cost one batch per generation instead of one each; each run
        is the run it would be alone.

    Returns
    -------
    IdentificationResult

    Raises
    ------
    ConfigError
        Bad ``runs``/``popsize``/``options``/``scheduler``, a checkpoint of other arguments, or an
        ``evaluate`` that returns the wrong shape.
    HbisError
        ``evaluate`` returned a non-finite value.
    """
    if not isinstance(space, ParameterSpace):
        raise ConfigError(f"space must be a ParameterSpace, got {type(space).__name__}")
    if int(runs) != runs or runs < 1:
        raise ConfigError(f"runs must be a positive integer, got {runs}")
    runs = int(runs)
    popsize = default_popsize(space.n) if popsize is None else popsize
    if int(popsize) != popsize or popsize < 2:
        raise ConfigError(f"popsize must be an integer >= 2, got {popsize}")
    popsize = int(popsize)
    import cma

    options = dict(options or {})
    reserved = sorted(_RESERVED_OPTIONS & set(options))
    if reserved:
        raise ConfigError(f"options {reserved} are set by the driver; use the keyword arguments instead")
    unknown = sorted(set(options) - set(cma.CMAOptions()))
    if unknown:
        raise ConfigError(f"unknown pycma options {unknown}")

    for k, other in enumerate(starts):
        if not isinstance(other, ParameterSpace) or (other.names, other.lower, other.upper, other.log_scale) != (
                space.names, space.lower, space.upper, space.log_scale):
            raise ConfigError(f"starts[{k}] must be a ParameterSpace of the parameters and bounds of space")
    signature = _signature(space, runs, seed, popsize, options, tuple(starts))
    path = Path(checkpoint) if checkpoint is not None else None
    state = _load(path, signature) if path is not None else None
    if state is None:
        seeds = ipop_seeds(seed, runs)
        state = _State(
            signature=signature,
            active=[_new_run(space, popsize * 2**r, s, options, r) for r, s in enumerate(seeds)]
            + [_new_run(other, popsize, seeds[0], options, runs + k) for k, other in enumerate(starts)],
            finished=[],
        )
    else:
        log.info("resuming %s at generation %d (%d runs finished)", path, state.generation, len(state.finished))

    if state.active:
        with _Evaluator(evaluate, scheduler) as evaluator, _progress_bar(progress) as bar:
            while state.active:
                bar.update(_generation(state, evaluator, space))
                if path is not None:
                    _save(path, state)
                best = min([r.f for _, r in state.finished] + [r.es.result.fbest for r in state.active])
                bar.set_postfix(best=f"{best:.4g}", runs=f"{len(state.finished)}/{runs + len(starts)}",
                                refresh=False)

    finished = [r for _, r in sorted(state.finished, key=lambda t: t[0])]
    xs = np.array([r.x for r in finished])
    fs = np.array([r.f for r in finished])
    best = int(np.argmin(fs))
    return IdentificationResult(
        space=space,
        best_x=finished[best].x,
        best_f=finished[best].f,
        runs=tuple(finished),
        repeat=repeatability(xs, fs, space.span, tol_x=tol_x, tol_f=tol_f),
        on_bound=space.on_bound(np.asarray(finished[best].x)),
    )
