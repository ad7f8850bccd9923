"""Solver benchmark: per backend, the mean per-step solve time, the whole test-9
simulation time (6 s at h = 1 ms) and its deviation from the native solver, plus
the same model in OpenSeesPy (optional extra ``bench``), all in one run.

    python solvers_bench/run.py [--repeat N]

Times are medians of N runs after one warm-up run (numba compilation and solver
imports excluded).  ``per-step solve`` is the backend's own solve time measured
by calling its session on the QPs of the native run.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import hbis
from hbis.engine import kernel
from hbis.engine.backends import available_backends, get_backend
from hbis.engine.simulate import step_data

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT.parent / "shared" / "data" / "reference" / "test09_free.npz"


def _median_time(fn, repeat):
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def _per_step_solve(name, cfg, n_qp=2000):
    """Mean time of one backend solve on the first ``n_qp`` QPs of test 9."""
    asm = cfg.building.assemble()
    sd = step_data(asm, cfg.dt)
    res = hbis.simulate(cfg)
    P = cfg.load.forces(asm, res.time)
    ub = (sd.U > 0).astype(float)
    b = get_backend(name)
    opts = {**b.defaults}
    opts.pop("check_tol", None)
    session = b.setup(sd.Dn, -ub, ub, opts)
    vstar, q = np.zeros(asm.n_dof), np.zeros(sd.U.size)
    qs = []
    for i in range(n_qp):
        kernel.predict(i, sd, P, res.u, res.v, res.u_p, res.F_e, vstar, q)
        qs.append(q.copy())
    x = np.zeros(sd.U.size)
    session.solve(qs[0], x, -ub, ub)  # warm-up (compilation, first-call set-up)
    t0 = time.perf_counter()
    for q in qs:
        x, _ = session.solve(q, x, -ub, ub)
    return (time.perf_counter() - t0) / n_qp


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    cfg = hbis.load_config(ROOT / "examples" / "augusta_test9.toml")
    t_native, ref = _median_time(lambda: hbis.simulate(cfg, solver="native"), args.repeat)
    u_ref = np.load(REF)["u"] if REF.exists() else None
    rows = []
    for name in available_backends():
        t_sim, res = _median_time(lambda: hbis.simulate(cfg, solver=name), args.repeat if name != "clarabel" else 1)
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
        ops = (statistics.median(times), np.abs(out["u"] - u_ref).max() if u_ref is not None else float("nan"))
    except ImportError as exc:
        print(f"OpenSeesPy: {exc}")
    print(f"Augusta test 9, 6000 steps of 1 ms; medians of {args.repeat} runs\n")
    print(f"{'backend':10s} {'per-step solve':>15s} {'simulation':>11s} {'vs native':>10s} "
          f"{'max |u-u_ref|':>14s} {'x OpenSeesPy':>13s}")
    for name, step, t_sim, dev, dref in rows:
        ratio = f"{t_sim / ops[0]:.3f}" if ops else "-"
        print(f"{name:10s} {step * 1e6:12.2f} us {t_sim:10.4f}s {dev:10.1e} {dref * 1e3:11.5f} mm {ratio:>13s}")
    if ops:
        print(f"{'OpenSeesPy':10s} {'':>15s} {ops[0]:10.4f}s {'':>10s} {ops[1] * 1e3:11.5f} mm {1.0:13.3f}")
        print(f"\nnative end to end is {ops[0] / t_native:.1f}x faster than OpenSeesPy "
              f"({t_native * 1e3:.2f} ms vs {ops[0] * 1e3:.1f} ms)")
        fastest = min((r for r in rows if r[0] != "native"), key=lambda r: r[2])
        print(f"fastest qpsolvers backend: {fastest[0]} at {fastest[2] / ops[0]:.2f}x OpenSeesPy")
    return 0


if __name__ == "__main__":
    sys.exit(main())
