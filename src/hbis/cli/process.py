"""``hbis process RECORD [--json] [--plot DIR] [--out FILE]``: run the Ch 2 chain on a test or a dataset."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hbis.io import strict_json
from hbis.errors import ConfigError, RecordError
from hbis.io.records import load_dataset, load_test

if TYPE_CHECKING:  # the processing chain needs scipy.signal: imported in run()
    from hbis.signal import ProcessedTest


def register(subparsers) -> None:
    """Add the ``process`` sub-command."""
    p = subparsers.add_parser(
        "process",
        help="adjust release-test records: velocities, displacements, relative response, drifts",
        description="Run the signal processing chain (strong-motion window, baseline fitting, "
        "relative response, drifts) on one test (.csv.gz or .json) or on every test of a folder.",
    )
    p.add_argument("record", help="test file (.csv.gz or .json) or dataset folder")
    p.add_argument("--json", action="store_true", help="print a JSON array, one object per test")
    p.add_argument("--plot", metavar="DIR", help="write PNG figures into DIR")
    p.add_argument("--out", metavar="FILE", help="write the processed arrays to an .npz file")
    p.add_argument(
        "--story-heights",
        metavar="H1,H2,...",
        help="story heights from the base up, m (default: Augusta's, hbis.signal.AUGUSTA_STORY_HEIGHTS_M)",
    )
    p.add_argument("--lowcut", type=float, default=0.30, metavar="HZ",
                   help="corner of the low-cut FIR of the relative response (default 0.30 Hz)")
    p.set_defaults(func=run)


def _heights(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"--story-heights: expected comma-separated numbers, got {text!r}") from None
    if not values or not all(math.isfinite(v) and v > 0 for v in values):
        raise ConfigError(f"--story-heights: heights must be positive numbers, got {text!r}")
    return values


def summary(p: ProcessedTest) -> dict:
    """The JSON object of one processed test."""
    from hbis.signal import fourier_amplitude, spectral_peaks

    return {
        "test_id": p.test_id,
        "t1": p.t1,
        "t2": p.t2,
        "t2_base": p.t2_base,
        "td": {name: w.td for name, w in p.windows.items()},
        "td_relative": {name: w.td for name, w in p.windows_rel.items()},
        "window": {
            name: {"t1": w.t1, "t2": w.t2, "eps1": w.eps1, "eps_v": w.eps_v,
                   "trend_interval": list(w.trend_interval), "automatic": w.automatic}
            for name, w in p.windows.items()
        },
        "u0": p.u0,
        "u_res": p.u_res,
        "e2": p.e2,
        "peaks": p.peaks(),
        "spectral_peaks_hz": {
            name: spectral_peaks(*fourier_amplitude(p.acc[lev], p.dt), n=4, f_min=0.2).tolist()
            for lev, name in enumerate(p.channels)
        },
    }


def _npz(path: Path, tests: list[ProcessedTest]) -> None:
    arrays = {}
    for p in tests:
        for key in ("time", "raw_acc", "acc", "vel", "disp", "rel_acc", "rel_vel", "rel_disp",
                    "rel_acc_b", "rel_vel_b", "rel_disp_b", "rel_disp_filtered",
                    "rel_disp_b_filtered", "drift", "drift_b", "drift_filtered"):
            arrays[f"{p.test_id}/{key}"] = getattr(p, key)
        if p.base_disp_measured is not None:
            arrays[f"{p.test_id}/base_disp_measured"] = p.base_disp_measured
        arrays[f"{p.test_id}/channels"] = np.array(p.channels)
        arrays[f"{p.test_id}/t1_t2"] = np.array([p.t1, p.t2])
    np.savez_compressed(path, **arrays)


def run(args) -> int:
    """Process the record(s); print a table or JSON; write plots and arrays on request."""
    from hbis.signal import AUGUSTA_STORY_HEIGHTS_M, process_test

    heights = AUGUSTA_STORY_HEIGHTS_M if args.story_heights is None else _heights(args.story_heights)
    source = Path(args.record)
    if source.is_dir():
        records = load_dataset(source)
    elif source.exists():
        records = [load_test(source)]
    else:
        raise RecordError(f"{source}: no such file or directory")
    tests = [process_test(r, story_heights_m=heights, lowcut_hz=args.lowcut) for r in records]
    if args.json:
        print(strict_json.dumps([summary(p) for p in tests], indent=2))
    else:
        print(f"{'test':>6} {'t1 (s)':>9} {'td base (s)':>11} {'u0 (m)':>8} {'u_res (m)':>9} "
              f"{'e2 (%)':>8} {'peak v_b (m/s)':>14}")
        for p in tests:
            e2 = "-" if p.e2 is None else f"{p.e2:.4f}"
            print(f"{p.test_id:>6} {p.t1:9.3f} {p.windows[p.channels[0]].td:11.3f} {p.u0:8.4f} "
                  f"{p.u_res:9.4f} {e2:>8} {p.peaks()[p.channels[0]]['vel_mps']:14.4f}")
    if args.plot:
        from hbis.reports.signal_plots import plot_processed

        for rec, p in zip(records, tests):
            plot_processed(rec, p, args.plot)
    if args.out:
        _npz(Path(args.out), tests)
    return 0
