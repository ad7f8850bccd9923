"""Solver benchmark: per backend, the mean per-step solve time, the whole test-9
simulation time (6 s at h = 1 ms) and its deviation from the native solver, plus
the same model in OpenSeesPy (optional extra ``bench``), all in one run.

    python solvers_bench/run.py [--repeat N]

Times are medians of N runs after one warm-up run (numba compilation and solver
imports excluded).  ``per-step solve`` is the mean time the backend's session
spends in its solve calls during one run (the rest of a step — predictor,
corrector, the KKT check, the call from the compiled loop — is in the
simulation time).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import hbis
from hbis.engine.backends import BACKENDS, available_backends, get_backend

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT.parent / "shared" / "data" / "reference" / "test09_free.npz"


def _times(fn, repeat):
    """Median and best wall time of ``repeat`` calls after a warm-up, and the last answer."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times), out


class _Timed:
    """A backend session that times its own solve calls."""

    def __init__(self, session):
        self.session, self.seconds, self.calls = session, 0.0, 0

    def solve(self, q, x0, lb, ub):
        t0 = time.perf_counter()
        out = self.session.solve(q, x0, lb, ub)
        self.seconds += time.perf_counter() - t0
        self.calls += 1
        return out


def _per_step_solve(name, cfg):
    """Mean time of the backend's own solve per step, inside one whole test-9 run
    (native: the whole compiled step)."""
    if name == "native":
        return min(hbis.simulate(cfg).wall_s for _ in range(50)) / (cfg.duration / cfg.dt)
    b = get_backend(name)
    timed = []

    class TimedBackend(b):
        """The backend with every session wrapped in a :class:`_Timed` (the registry holds
        backend classes, whose ``setup`` classmethod makes the sessions)."""

        @classmethod
        def setup(cls, *args):
            timed.append(_Timed(b.setup(*args)))
            return timed[-1]

    BACKENDS[b.name] = TimedBackend
    try:
        hbis.simulate(cfg, solver=name)
    finally:
        BACKENDS[b.name] = b
    return timed[0].seconds / timed[0].calls if timed and timed[0].calls else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    cfg = hbis.load_config(ROOT / "examples" / "augusta_test9.toml")
    # the native run takes well under a millisecond: many more repeats
    t_native, best_native, ref = _times(lambda: hbis.simulate(cfg, solver="native"), 100 * args.repeat)
    u_ref = np.load(REF)["u"] if REF.exists() else None
    rows = []
    for name in available_backends():
        if name == "native":
            t_sim, res = t_native, ref
        else:
            t_sim, _, res = _times(lambda: hbis.simulate(cfg, solver=name), args.repeat if name != "clarabel" else 1)
        step = _per_step_solve(name, cfg)
        dev = np.abs(res.u - ref.u).max()
        dref = np.abs(res.u - u_ref).max() if u_ref is not None else float("nan")
        rows.append((name, step, t_sim, dev, dref))
    ops = None
    try:
        sys.path.insert(0, str(ROOT / "solvers_bench"))
        from opensees_test9 import run_opensees_test9

        run_opensees_test9()
        times = [run_opensees_test9()["wall_s"] for _ in range(args.repeat)]
        out = run_opensees_test9()
        ops = (statistics.median(times), min(times),
               np.abs(out["u"] - u_ref).max() if u_ref is not None else float("nan"))
    except ImportError as exc:
        print(f"OpenSeesPy: {exc}")
    print(f"Augusta test 9, 6000 steps of 1 ms; medians of {args.repeat} runs (native: of {100 * args.repeat})\n")
    print(f"{'backend':10s} {'per-step solve':>15s} {'simulation':>13s} {'vs native':>10s} "
          f"{'max |u-u_ref|':>14s} {'x OpenSeesPy':>13s}")
    for name, step, t_sim, dev, dref in rows:
        ratio = f"{t_sim / ops[0]:.4f}" if ops else "-"
        print(f"{name:10s} {step * 1e6:12.3f} us {t_sim * 1e3:10.3f} ms {dev:10.1e} {dref * 1e3:11.5f} mm {ratio:>13s}")
    if ops:
        print(f"{'OpenSeesPy':10s} {'':>15s} {ops[0] * 1e3:10.3f} ms {'':>10s} {ops[2] * 1e3:11.5f} mm {1.0:13.4f}")
        print(f"\n(native per-step figure: the whole compiled step)")
        print(f"native end to end is {ops[0] / t_native:.1f}x faster than OpenSeesPy "
              f"({t_native * 1e3:.3f} ms vs {ops[0] * 1e3:.1f} ms, medians; best {best_native * 1e3:.3f} ms vs "
              f"{ops[1] * 1e3:.1f} ms: {ops[1] / best_native:.1f}x)")
        fastest = min((r for r in rows if r[0] != "native"), key=lambda r: r[2])
        print(f"fastest qpsolvers backend: {fastest[0]} at {fastest[2] / ops[0]:.2f}x OpenSeesPy")
    return 0


if __name__ == "__main__":
    sys.exit(main())
