"""Wall time and held-out errors of the device loop on the measured friction damper (36-lb tests).

    python solvers_bench/device_loop_bench.py                 # six sines -> Kocaeli DBE, one run
    python solvers_bench/device_loop_bench.py --fold ID       # one leave-one-record-out fold
    python solvers_bench/device_loop_bench.py --loo OUT.jsonl # every fold, one process each

A fold trains on the other 36-lb records (of the six sines and the Kocaeli DBE stroke), lets the
loop choose its model by its own leave-one-record-out cross-validation over them, and scores the
left-out record (initial state from its first 10 %), beside every one-state baseline fitted the
same way. Each fold prints one JSON line: record, chosen model, its NRMSE, the baselines', wall
time [s]. The figures are in docs/loop.md.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("HBIS_SHARED", ROOT.parent / "shared")) / "data" / "real" / "friction_damper_brfd"
SINES = tuple(f"d2_sine_{s}_36lb" for s in ("0.25Hz_1in", "0.5Hz_1in", "1Hz_1in", "1Hz_0.5in", "1Hz_1.5in",
                                              "2Hz_0.5in"))
QUAKE = "d2_eq_KocaeliDBE_36lb"
RECORDS = SINES + (QUAKE,)


def fold(held: str) -> dict:
    from hbis.loop.device import diagnose_device_dataset

    t0 = time.perf_counter()
    r = diagnose_device_dataset(DATA, train=[i for i in RECORDS if i != held], validate=[held], progress=False)
    d = r.diagnosis
    label = d.final.model.label()
    return {"record": held, "model": label, "nrmse": d.validate_errors[label][held],
            "cv_error": d.final.cv_error, "state": d.validate_states[label][held],
            "baselines": {b.fit.model.label(): b.validate_errors[held] for b in r.baselines},
            "beats_every_baseline": r.beats_baselines()[held], "wall_time_s": time.perf_counter() - t0}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fold", metavar="ID", help="one fold: leave this record out")
    ap.add_argument("--loo", metavar="OUT", help="every fold (one subprocess each), JSON lines appended to OUT")
    args = ap.parse_args()
    if args.loo:
        for held in RECORDS:
            line = subprocess.run([sys.executable, __file__, "--fold", held], check=True, capture_output=True,
                                  text=True).stdout.strip().splitlines()[-1]
            with open(args.loo, "a", encoding="utf-8") as fh:
                fh.write(line + "\n")
            print(line, flush=True)
        return 0
    if args.fold:
        print(json.dumps(fold(args.fold)))
        return 0
    from hbis.loop.device import diagnose_device_dataset

    t0 = time.perf_counter()
    r = diagnose_device_dataset(DATA, train=list(SINES), validate=[QUAKE], progress=None)
    d = r.diagnosis
    label = d.final.model.label()
    print(json.dumps({"train": "six 36-lb sines", "record": QUAKE, "model": label,
                      "nrmse": d.validate_errors[label][QUAKE], "cv_error": d.final.cv_error,
                      "baselines": {b.fit.model.label(): b.validate_errors[QUAKE] for b in r.baselines},
                      "state": d.validate_states[label][QUAKE], "candidates": [c.as_dict() for c in d.candidates],
                      "wall_time_s": time.perf_counter() - t0, "cpus": os.cpu_count(),
                      "load_average": os.getloadavg()}, indent=1))
    print("\n".join(r.pointer.text))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
