"""Identification benchmark: wall time and evaluations per second of stage 1
(rigid and flexible models, 10 IPOP restarts), stage 2 and the batched kernel,
on one twin test, in one run.

    python solvers_bench/identify_bench.py [--test 09] [--runs 10]

Stages run through ``hbis identify`` (default scheduler) so that the figures are
what a user waits for.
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

from hbis.engine import Release
from hbis.engine.batch import BatchModel, simulate_batch
from hbis.cli import main as cli_main
from hbis.identify.stage1 import isolation_building, per_unit_mass
from hbis.model import Superstructure

ROOT = Path(__file__).resolve().parents[1]
TWIN = ROOT.parent / "shared" / "data" / "augusta-twin"


def kernel_throughput(n: int = 64, flexible: bool = True) -> float:
    """Candidate runs per second of the batched kernel on test 9 (6000 steps)."""
    truth = json.loads((TWIN / "truth.json").read_text())["declared_model"]["superstructure"]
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


def _stage(args, stage, *extra):
    """Run one ``hbis identify`` stage; return its JSON and the wall time."""
    buf = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(buf):
        rc = cli_main(["identify", str(TWIN), "--test", args.test, "--stage", stage, "--runs", str(args.runs),
                       "--seed", "1", "--json", *extra])
    wall = time.perf_counter() - t0
    if rc != 0:
        raise SystemExit(f"hbis identify --stage {stage} failed")
    out = json.loads(buf.getvalue())
    return (out[0] if isinstance(out, list) else out), wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--test", default="09")
    ap.add_argument("--runs", type=int, default=10)
    args = ap.parse_args(argv)
    print(f"batched kernel, 64 candidates x 6000 steps: rigid {kernel_throughput(flexible=False):.0f} runs/s, "
          f"4 DOF {kernel_throughput():.0f} runs/s")
    print(f"\ntest {args.test}, {args.runs} runs per stage (hbis identify, wall time including processing):")
    print(f"{'stage':24s} {'wall (s)':>9s} {'evaluations':>12s} {'eval/s':>9s} {'repeat':>8s}")
    declared = json.loads((TWIN / "truth.json").read_text())["declared_model"]["superstructure"]
    ss_file = Path(tempfile.mkdtemp()) / "declared_superstructure.json"
    ss_file.write_text(json.dumps({"building_mass_t": 2400.0, "masses_t": declared["masses_t_at_2400"][1:],
                                   "frequencies_hz": declared["fixed_base_freq_hz"],
                                   "damping": declared["damping_ratio"], "modes": declared["mode_shapes_columns"]}))
    flexible = ("--model", "flexible", "--superstructure", str(ss_file))
    for stage, extra in (("isolation", ()), ("isolation", flexible), ("superstructure", ())):
        out, wall = _stage(args, stage, *extra)
        name = stage + (" (flexible)" if extra else "")
        n = out.get("evaluations") or sum(r.get("evaluations", 0) for r in out.get("runs", []))
        print(f"{name:24s} {wall:9.2f} {n:12d} {n / wall:9.0f} {str(out.get('repeat', '')):>8s}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
