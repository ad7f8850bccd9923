"""The release loop's per-candidate costs, in one run, interleaved (medians of N rounds):

* building one candidate (``BaseModel.scaled_building``: the full building, its effects and the
  mass from the push force) for the effect sets the loop evaluates most;
* simulating a CMA-ES population of 12 candidates of one release test
  (:func:`hbis.engine.batch.simulate_release`) on one thread and on the shared pool;
* the worker threads: a pool made once (``hbis.engine.batch._pool``) against one made per call;
* reading each candidate's history on the records' time axis: the compiled loop against the
  NumPy slices it replaced (checked equal to the bit);
* the simulations again after :func:`hbis.cli.keep_freed_memory` (what ``hbis`` sets for its
  process): freed arrays reused instead of returned to the system as pages to fault in anew.

    python solvers_bench/loop_speed.py [--rounds N]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from loop_injection import DT, synthetic  # noqa: E402  (the synthetic Augusta release tests)

from hbis.cli import keep_freed_memory  # noqa: E402
from hbis.engine.batch import _pool, _sample_from, simulate_release  # noqa: E402
from hbis.loop.release.effects import (AppliedEffect, model_effects, superstructure_modes,  # noqa: E402
                                       superstructure_scale)
from hbis.model.loads import Release  # noqa: E402


def _applied(effect, **values):
    v = {p.name: (p.null if p.null is not None else p.lower) for p in effect.parameters}
    v.update(values)
    return AppliedEffect(effect, v)


def _numpy_sampling(x, i0, w, ok, rows, dest):
    """The former reading of the histories: per candidate, contiguous slices and a transpose."""
    n_levels, n_samples = dest.shape[1:]
    for r in range(x.shape[0]):
        if ok[r]:
            y = x[r, i0[r]:i0[r] + n_samples, :n_levels]
            dest[rows[r]] = ((1 - w[r]) * y + w[r] * x[r, i0[r] + 1:i0[r] + 1 + n_samples, :n_levels]).T


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=100)
    args = ap.parse_args(argv)

    base, data, start, _ = synthetic(None)
    d = data[0]
    n_samples = d.disp.shape[1]
    iso = start[d.test_id]
    lib = {e.name: e for e in model_effects(3)}
    scale, modes = superstructure_scale(), superstructure_modes(3)
    sets = {
        "base": [_applied(scale, scale=1.05)],
        "base + breakaway": [_applied(scale, scale=1.05), _applied(lib["breakaway_friction"], mu_static_ratio=1.5)],
        "base + modes + dof:roof": [_applied(scale, scale=1.05), _applied(modes, f1_factor=1.02, f2_factor=0.98),
                                    _applied(lib["dof:roof"], mass_ratio=0.01, freq_hz=3.0, zeta_a=0.02)],
    }
    moved = dataclasses.replace(iso, m=iso.m * 1.01)  # a candidate whose mass the push force rescales
    population = [base.building(dataclasses.replace(iso, m=iso.m * (1 + 0.01 * i))) for i in range(12)]
    release = Release(d.u0)

    def fresh_pool():
        with ThreadPoolExecutor(2) as pool:
            list(pool.map(abs, range(2)))

    rng = np.random.default_rng(0)
    x = rng.standard_normal((12, n_samples + 60, 4))
    i0 = rng.integers(0, 50, 12)
    w = rng.random(12)
    ok, rows = np.ones(12, dtype=bool), np.arange(12)
    dest_a, dest_b = np.full((12, 4, n_samples), np.nan), np.full((12, 4, n_samples), np.nan)
    _sample_from(x, i0, w, ok, rows, dest_a)
    _numpy_sampling(x, i0, w, ok, rows, dest_b)
    assert np.array_equal(dest_a, dest_b), "compiled and NumPy sampling differ"

    cases = {f"build one candidate: {k}": (lambda e=e: base.scaled_building(moved, e, d)) for k, e in sets.items()}
    cases |= {
        "simulate 12 candidates, 1 thread": lambda: simulate_release(population, release, DT, n_samples, 4, 1),
        "simulate 12 candidates, shared pool": lambda: simulate_release(population, release, DT, n_samples, 4),
        "2 trivial tasks, pool made per call": fresh_pool,
        "2 trivial tasks, shared pool": lambda: list(_pool().map(abs, range(2))),
        "sample 12 histories, compiled": lambda: _sample_from(x, i0, w, ok, rows, dest_a),
        "sample 12 histories, NumPy slices": lambda: _numpy_sampling(x, i0, w, ok, rows, dest_b),
    }
    _report(cases, args.rounds, "glibc's defaults")
    if keep_freed_memory():
        _report({k: f for k, f in cases.items() if k.startswith("simulate")}, args.rounds,
                "freed memory kept (hbis.cli.keep_freed_memory)")


def _report(cases, rounds: int, title: str) -> None:
    times = {k: [] for k in cases}
    for f in cases.values():
        f()
    for _ in range(rounds):
        for k, f in cases.items():
            t0 = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t0)
    print(f"median of {rounds} interleaved rounds [ms], {title}")
    for k, v in times.items():
        print(f"  {k:45s} {1e3 * statistics.median(v):8.3f}")


if __name__ == "__main__":
    main()
