"""Injection benchmark of the release loop: every family of tests/loop_injection.py at three sizes.

For each (family, size) the loop runs on two synthetic release tests with one injected effect (another
law of the family where one exists, random parameters within its range) and prints whether it named
the family first (or said its first effect is ambiguous with it), what it added, the held-out error
before and after, the held-out error of the injected model itself (``injected %``: what finding
the effect exactly would reach; ``*`` where that is a drop the acceptance rule would take, so
that a "NO" there is a miss, not an effect the records cannot show), the number of optimiser
failures and the wall time. ``--sizes medium`` runs one size.

    python solvers_bench/loop_injection.py [--sizes small,medium,large] [--families a,b] [--seed 3]
                                           [--specimen augusta|light]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from loop_injection import FAMILIES, SIZES, SPECIMENS, injected_heldout, named, synthetic  # noqa: E402

from hbis.loop.release.diagnose import ReleaseSettings, diagnose_release_data  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default=",".join(SIZES))
    ap.add_argument("--families", default=",".join([*FAMILIES, "none"]))
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--specimen", choices=sorted(SPECIMENS), default="augusta",
                    help="the building the tests are made on (loop_injection.SPECIMENS)")
    args = ap.parse_args(argv)
    rule = ReleaseSettings().rule
    print("| family | size | named | added | held-out before → after % | injected % | failures | wall s |")
    print("|---|---|---|---|---|---|---|---|")
    for fam in args.families.split(","):
        family = None if fam == "none" else fam
        for size in (args.sizes.split(",") if family else ["-"]):
            t = time.perf_counter()
            base, data, start, truth = synthetic(family, size if family else "medium", args.seed,
                                                 SPECIMENS[args.specimen])
            d = diagnose_release_data(base, data[:1], data[1:], start)
            wall = time.perf_counter() - t
            ref = "-"
            if family:
                r = injected_heldout(family, size, args.seed, SPECIMENS[args.specimen], base, data, start)
                drop = d.heldout_error_before - r
                ref = f"{r:.2f}{'*' if drop >= rule.required_drop(d.heldout_error_before) else ''}"
            ok = named(d, family) if family else not d.effects
            fails = sum(c.status == "optimiser failure" for c in d.candidates)
            added = " + ".join(f"{a.effect.name}" for a in d.effects) or "none"
            amb = "; ".join(a.as_dict()["statement"] for a in d.ambiguities)
            print(f"| {fam} | {size} | {'yes' if ok else 'NO'} | {added}{' (' + amb + ')' if amb else ''} | "
                  f"{d.heldout_error_before:.2f} → {d.heldout_error_after:.2f} | {ref} | {fails} | {wall:.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
