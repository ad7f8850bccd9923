"""Independent fits of one diagnosis round in forked worker processes.

The probes of a round's candidates are independent fits of one current model, and so are the
refits of its leaders with their held-out errors. Each is mostly Python building candidate
models, which holds the interpreter, so threads do not run two of them side by side; processes
do. A forked child inherits the problem, its records and the task
list, so only a task's index goes to it, and its result comes back pickled by ``cloudpickle``
(a fitted model holds effects whose functions are made at run time). Each child is pinned to
one of the parent's CPUs and runs its batches on one thread there.

Every task runs exactly as it would in the parent (same seeds, same budgets), so the results do
not depend on the number of workers (tested); where ``fork`` is not available (Windows, or one
CPU) the map runs in this process.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from hbis.engine.batch import available_cpus

__all__ = ["fork_map"]

#: (function, items) of the map being run, read by the forked children.
_TASKS: tuple[Callable[[Any], Any], list] | None = None


def _start(counter) -> None:
    """Worker set-up: pin to the next of the CPUs inherited from the parent, so that the batched
    kernel, which runs on as many threads as the process has CPUs, runs on one."""
    with counter.get_lock():
        k = counter.value
        counter.value += 1
    if hasattr(os, "sched_setaffinity"):
        cpus = available_cpus()
        os.sched_setaffinity(0, {cpus[k % len(cpus)]})


def _run(i: int) -> bytes:
    import cloudpickle

    fn, items = _TASKS
    return cloudpickle.dumps(fn(items[i]))


def fork_map(fn: Callable[[Any], Any], items: Iterable[Any], workers: int | None = None) -> Iterator[Any]:
    """``fn(item)`` of every item, in order, computed in up to ``workers`` forked processes
    (default: one per available CPU; 1 or no ``fork``: here, one after the other).

    ``fn`` should return its expected failures as values: an exception raised in a child ends
    the map."""
    global _TASKS
    items = list(items)
    n = min(workers or len(available_cpus()), len(items))
    if n <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        yield from (fn(x) for x in items)
        return
    if _TASKS is not None:
        raise RuntimeError("fork_map is not re-entrant")
    _TASKS = (fn, items)
    try:
        ctx = multiprocessing.get_context("fork")
        with ctx.Pool(n, initializer=_start, initargs=(ctx.Value("i", 0),)) as pool:
            for out in pool.imap(_run, range(len(items))):
                yield pickle.loads(out)
    finally:
        _TASKS = None
