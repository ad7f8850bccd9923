"""Benchmark: elastic response spectrum of El Centro 180 (NGA-West2), 200 periods, ζ = 5 %.

Times :func:`hbis.earthquake.spectra.response_spectrum` and compares its spectral
displacement with an exact scipy reference — ``scipy.signal.lsim`` with first-order hold
over the record, one step ramping to zero, then 1.5 natural periods of free vibration sampled
at T/4000 — and, when installed, with eqsig (``sdof.pseudo_response_spectra``, Nigam–Jennings
without a free-vibration tail) and pyrotd (``calc_spec_accels``, frequency domain, as documented).

Run:  python solvers_bench/spectra_bench.py [--repeat 20] [--json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from scipy.signal import lsim

from hbis.earthquake.spectra import response_spectrum
from hbis.io.ground_motion import read_ground_motion

RECORD = Path(__file__).resolve().parents[1] / "data" / "ground_motions" / "RSN6_IMPVALL.I_I-ELC180-hor1.AT2"
PERIODS = np.geomspace(0.05, 10.0, 200)
ZETA = 0.05


def reference_sd(acc: np.ndarray, dt: float, periods: np.ndarray, zeta: float) -> np.ndarray:
    """Exact spectral displacement by scipy's first-order-hold simulation (record + free vibration)."""
    padded = np.append(acc, 0.0)
    t = np.arange(padded.size) * dt
    out = np.empty(periods.size)
    for i, period in enumerate(periods):
        w = 2.0 * np.pi / period
        system = (np.array([[0.0, 1.0], [-w * w, -2.0 * zeta * w]]), np.array([[0.0], [-1.0]]), np.eye(2), np.zeros((2, 1)))
        _, _, x = lsim(system, padded, t, interp=True)
        t_tail = np.arange(6000) * (1.5 * period / 6000)
        _, _, x_tail = lsim(system, np.zeros(t_tail.size), t_tail, X0=x[-1], interp=True)
        out[i] = max(np.max(np.abs(x[:, 0])), np.max(np.abs(x_tail[:, 0])))
    return out


def best_time(func, repeat: int) -> float:
    """Smallest wall time of ``repeat`` calls (s), after one warm-up call."""
    func()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20)
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    args = parser.parse_args()

    record = read_ground_motion(RECORD)
    acc, dt = record.acc, record.dt
    w = 2.0 * np.pi / PERIODS
    start = time.perf_counter()
    ref = reference_sd(acc, dt, PERIODS, ZETA)
    ref_time = time.perf_counter() - start
    rows = {"scipy lsim reference": {"time_s": ref_time, "max_rel_dev": 0.0, "at_period_s": None}}

    def compare(name, func, sd_of):
        elapsed = best_time(func, args.repeat)
        dev = np.abs(sd_of(func()) / ref - 1.0)
        k = int(np.argmax(dev))
        rows[name] = {
            "time_s": elapsed,
            "max_rel_dev": float(dev[k]),
            "at_period_s": float(PERIODS[k]),
            "rel_dev_at_4.5s": float(np.interp(4.5, PERIODS, sd_of(func()) / ref - 1.0)),
        }

    compare("hbis", lambda: response_spectrum(acc, dt, PERIODS, ZETA), lambda s: s.sd)
    try:
        from eqsig import sdof

        compare("eqsig", lambda: sdof.pseudo_response_spectra(acc, dt, PERIODS, ZETA), lambda s: s[0])
    except ImportError:
        rows["eqsig"] = "not installed"
    try:
        import pyrotd

        compare(
            "pyrotd",
            lambda: pyrotd.calc_spec_accels(dt, acc, 1.0 / PERIODS, ZETA),
            lambda s: s.spec_accel / w**2,
        )
    except ImportError:
        rows["pyrotd"] = "not installed"

    if args.json:
        print(json.dumps({"record": record.name, "n_periods": PERIODS.size, "zeta": ZETA, "results": rows}, indent=2))
        return 0
    print(f"{record.name}: {record.npts} samples, dt = {dt} s; {PERIODS.size} periods 0.05-10 s; zeta = {ZETA}")
    print(f"{'method':<22}{'time (s)':>10}{'max |SD/ref - 1|':>20}{'at T (s)':>10}{'SD/ref - 1 at 4.5 s':>22}")
    for name, row in rows.items():
        if isinstance(row, str):
            print(f"{name:<22}{row}")
            continue
        at = "" if row["at_period_s"] is None else f"{row['at_period_s']:.3f}"
        dev45 = "" if "rel_dev_at_4.5s" not in row else f"{row['rel_dev_at_4.5s']:+.2e}"
        print(f"{name:<22}{row['time_s']:>10.4f}{row['max_rel_dev']:>20.2e}{at:>10}{dev45:>22}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
