"""Identification benchmark: wall time and evaluations per second of stage 1 (rigid and
flexible models), stage 2, the one-stage full identification and the batched kernel, on one
twin test, in one run; the stage-2 fitness through the fused modal kernel against the same
fitness formed from stored histories.

    python solvers_bench/identify_bench.py [--test 09] [--runs 10] [--flexible-runs 3] [--stage2-runs 6]

Stages run through ``hbis identify`` (default scheduler) so that the figures are what a user
waits for. Run counts: stage 1 rigid with ``--runs`` IPOP restarts (10, the thesis' count);
the flexible model costs a kernel run per candidate (≈ 1.5 ms against the exact rigid
solver's 25 µs), so 10 restarts (≈ 450,000 evaluations) would take about 10 min: it gets
``--flexible-runs``; stage 2 gets ``--stage2-runs`` (6, the count the full stage's warm start
uses: with 10 the last population is 5,632 and the stage did not finish within 20 min here).
The full stage is its default: the two-stage warm start, then one joint fit.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hbis.cli import main as cli_main
from hbis.engine import Release
from hbis.engine.batch import BatchModel, simulate_batch
from hbis.identify.datasets import isolation_data, load_processed, superstructure_data
from hbis.identify.fitness import superstructure_fitness
from hbis.identify.full import FullFitness, full_buildings, full_names
from hbis.identify.pipeline import superstructure_search
from hbis.identify.stage2 import SuperstructureFitness, _participations, _split, complete_modes
from hbis.identify.stage1 import isolation_building, per_unit_mass
from hbis.model import Superstructure
from hbis.signal.sdof import sdof_histories

ROOT = Path(__file__).resolve().parents[1]
TWIN = ROOT.parent / "shared" / "data" / "augusta-twin"


def _declared() -> dict:
    return json.loads((TWIN / "truth.json").read_text())["declared_model"]["superstructure"]


def kernel_throughput(n: int = 64, flexible: bool = True) -> float:
    """Candidate runs per second of the batched kernel on test 9 (6000 steps)."""
    truth = _declared()
    ss = Superstructure.from_modal(truth["masses_t_at_2400"][1:], truth["fixed_base_freq_hz"],
                                   truth["damping_ratio"], truth["mode_shapes_columns"]) if flexible else None
    rng = np.random.default_rng(0)
    bs = [isolation_building(2400.0, 2116 * s, 600.0, 40.2, 157.07, 0.0, 16, per_unit_mass(ss, 2400.0) if ss else None)
          for s in np.exp(0.1 * rng.standard_normal(n))]
    batch = BatchModel.from_buildings(bs)
    simulate_batch(batch, Release(0.1011, 0.02), 0.001, 6.0)
    t0 = time.perf_counter()
    simulate_batch(batch, Release(0.1011, 0.02), 0.001, 6.0)
    return n / (time.perf_counter() - t0)


def stage2_fitness_cost(test: str, n: int = 352, repeats: int = 5) -> tuple[float, float, float]:
    """Evaluations per second of the stage-2 fitness on ``n`` candidates drawn in its search box
    (2-s window of ``test``): through the fused kernel (:class:`SuperstructureFitness`) and formed
    from the modal histories (:func:`sdof_histories`, the floors' response, then
    :func:`superstructure_fitness`), and their largest relative difference."""
    pr = load_processed(TWIN, [test])[0]
    s = superstructure_data(pr)
    space, total = superstructure_search(s.rel_vel.shape[0])
    fit = SuperstructureFitness(s.base_acc, s.rel_vel, s.rel_acc, s.dt, space.names, total_mass=total)
    lo, hi = np.asarray(space.lower), np.asarray(space.upper)
    X = lo + (hi - lo) * np.random.default_rng(0).random((n, lo.size))

    def from_histories(X):
        masses, _, periods, zetas, phi1 = _split(X, s.rel_vel.shape[0], False)
        W, _ = _participations(masses, complete_modes(masses, phi1))
        _, qd, qdd = sdof_histories(2 * np.pi / periods, zetas, s.base_acc, s.dt)
        return superstructure_fitness(s.rel_vel, s.rel_acc, W @ qd, W @ qdd, masses=masses, total_mass=total)

    rates = []
    for f in (fit, from_histories):
        f(X)
        t0 = time.perf_counter()
        for _ in range(repeats):
            out = f(X)
        rates.append(n * repeats / (time.perf_counter() - t0))
    return rates[0], rates[1], float(np.max(np.abs(fit(X) / from_histories(X) - 1)))


def full_fitness_cost(test: str, x: dict, n: int = 64) -> tuple[float, float, int]:
    """Milliseconds per candidate of the one-stage fitness and of its kernel call alone, on a
    batch of ``n`` candidates scattered 1 % around ``x`` (the joint fit's solution), and the
    kernel's time steps."""
    pr = load_processed(TWIN, [test])[0]
    iso, sup = isolation_data(pr), superstructure_data(pr)
    fit = FullFitness(iso, sup)
    x0 = np.array([x[name] for name in full_names(iso.disp.shape[0] - 1)])
    X = x0 * np.exp(0.01 * np.random.default_rng(0).standard_normal((n, x0.size)))
    X[:, 4] = x0[4]
    duration = (iso.disp.shape[1] + 1) * iso.dt + 0.01
    batch = BatchModel.from_buildings(full_buildings(X, iso.disp.shape[0] - 1))
    fit(X)
    t0 = time.perf_counter()
    fit(X)
    t1 = time.perf_counter()
    simulate_batch(batch, Release(iso.u0, 0.02), iso.dt, duration)
    t2 = time.perf_counter()
    return 1e3 * (t1 - t0) / n, 1e3 * (t2 - t1) / n, int(round(duration / iso.dt))


def _stage(test: str, stage: str, runs: int | None, *extra):
    """Run one ``hbis identify`` stage; return its JSON and the wall time."""
    buf = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(buf):
        rc = cli_main(["identify", str(TWIN), "--test", test, "--stage", stage, "--seed", "1", "--json",
                       *(("--runs", str(runs)) if runs else ()), *extra])
    wall = time.perf_counter() - t0
    if rc != 0:
        raise SystemExit(f"hbis identify --stage {stage} failed")
    out = json.loads(buf.getvalue())
    return (out[0] if isinstance(out, list) else out), wall


def _row(name: str, runs, wall: float, n: int, repeat: str) -> None:
    print(f"{name:34s} {str(runs):>5s} {wall:9.1f} {n:12d} {n / wall:9.0f} {repeat:>7s}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--test", default="09")
    ap.add_argument("--runs", type=int, default=10, help="stage-1 (rigid) IPOP runs")
    ap.add_argument("--flexible-runs", type=int, default=3, help="stage-1 (flexible model) IPOP runs")
    ap.add_argument("--stage2-runs", type=int, default=6, help="stage-2 IPOP runs")
    args = ap.parse_args(argv)
    print(f"batched kernel, 64 candidates x 6000 steps: rigid {kernel_throughput(flexible=False):.0f} runs/s, "
          f"4 DOF {kernel_throughput():.0f} runs/s")
    fused, stored, diff = stage2_fitness_cost(args.test)
    print(f"stage-2 fitness, 352 candidates x 2 s at 1 kHz: fused kernel {fused:.0f} eval/s, from stored "
          f"histories {stored:.0f} eval/s (ratio {fused / stored:.2f}; largest relative difference {diff:.1e})")
    print(f"\ntest {args.test} (hbis identify, wall time including loading and processing the record):")
    print(f"{'stage':34s} {'runs':>5s} {'wall (s)':>9s} {'evaluations':>12s} {'eval/s':>9s} {'repeat':>7s}")
    declared = _declared()
    ss_file = Path(tempfile.mkdtemp()) / "declared_superstructure.json"
    ss_file.write_text(json.dumps({"building_mass_t": 2400.0, "masses_t": declared["masses_t_at_2400"][1:],
                                   "frequencies_hz": declared["fixed_base_freq_hz"],
                                   "damping": declared["damping_ratio"], "modes": declared["mode_shapes_columns"]}))
    flexible = ("--model", "flexible", "--superstructure", str(ss_file))
    for name, stage, runs, extra in (("stage 1, rigid (exact solver)", "isolation", args.runs, ()),
                                     ("stage 1, flexible (batched kernel)", "isolation", args.flexible_runs, flexible),
                                     ("stage 2", "superstructure", args.stage2_runs, ())):
        out, wall = _stage(args.test, stage, runs, *extra)
        _row(name, runs, wall, out["evaluations"], out["repeat"])
    out, wall = _stage(args.test, "full", None)
    _row("one-stage full: joint fit", 1, out["wall_s"], out["evaluations"], out["repeat"])
    two = out["two_stage"]
    n_two = sum(r["evaluations"] for key in ("isolation", "superstructure") for r in two["runs"][key])
    n_all = out["evaluations"] + n_two + two["isolation_refined"]["evaluations"]
    _row("one-stage full: all (warm start too)", "", wall, n_all, "")
    fit_ms, kernel_ms, steps = full_fitness_cost(args.test, out["parameters"])
    print(f"\none-stage fitness, 64 candidates x {steps} steps: {fit_ms:.2f} ms per candidate, "
          f"of which the batched kernel {kernel_ms:.2f} ms ({100 * kernel_ms / fit_ms:.0f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
