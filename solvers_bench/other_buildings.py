"""The whole chain on buildings other than Augusta: raw records → processing → identification → loop.

``loop_injection.py`` starts the loop from the exact superstructure; this bench writes the raw
records of ``tests/buildings.py`` (shear frames of 2, 3 and 4 storeys, declared effects only or one
effect of ``tests/loop_injection.py``) and runs ``hbis diagnose``'s path (:func:`diagnose_release`)
on each. It prints what the loop added, the errors, the error of the generator's own model on the
same tests (what the records allow: a miss whose refitted base is within the acceptance threshold
of it is not in the data), the stage-2 findings and the wall time.

    python solvers_bench/other_buildings.py [--buildings two,three,four] [--families none,friction.breakaway]
                                            [--size medium] [--seed 3] [--keep DIR]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from buildings import BUILDINGS, generator_errors, write_dataset  # noqa: E402
from loop_injection import named  # noqa: E402

from hbis.loop.release.diagnose import diagnose_release  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--buildings", default=",".join(BUILDINGS))
    ap.add_argument("--families", default="none", help="'none' and/or families of tests/loop_injection.py")
    ap.add_argument("--size", default="medium")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--keep", type=Path, help="write the datasets here instead of a temporary folder")
    args = ap.parse_args(argv)
    root = args.keep or Path(tempfile.mkdtemp(prefix="hbis-buildings-"))
    print("| building | family | named | added | train before → after % | held-out before → after % | "
          "generator train / held-out % | stage-2 findings | wall s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for building in args.buildings.split(","):
        for fam in args.families.split(","):
            family = None if fam == "none" else fam
            folder = root / f"{building}-{fam}"
            folder.mkdir(parents=True, exist_ok=True)
            write_dataset(folder, building, family, args.size, args.seed)
            t = time.perf_counter()
            d = diagnose_release(folder, progress=False)
            wall = time.perf_counter() - t
            ok = named(d, family) if family else not d.effects
            gen = generator_errors(folder, building, family, args.size, args.seed)
            g_train = sum(gen[t] for t in d.base.isolation) / len(d.base.isolation)
            g_held = sum(gen[t] for t in d.heldout_before) / max(len(d.heldout_before), 1)
            added = " + ".join(a.effect.name for a in d.effects) or "none"
            found = ", ".join(f.what for f in d.findings if f.stage == "superstructure") or "-"
            print(f"| {building} | {fam} | {'yes' if ok else 'NO'} | {added} | {d.error_before:.2f} → {d.error_after:.2f} | "
                  f"{d.heldout_error_before:.2f} → {d.heldout_error_after:.2f} | {g_train:.2f} / {g_held:.2f} | {found} | "
                  f"{wall:.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
