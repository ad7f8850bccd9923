"""The chain on records it has never seen: Coulomb oscillators with closed-form motion.

An independent check that the automatic window and the baseline fitting generalise:
one level only, a sudden (step) release, jack-like spikes before it, other
frequencies, friction levels, noise levels, offsets and offset changes than the
twins.  The exact motion is known in closed form: half-cycles
u = ±d + (u_k ∓ d) cos ω(t − t_k) with d = μg/ω², each reversal moving the centre,
until |u_k| ≤ d and the mass sticks.  One record goes through the CSV loader.
"""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np
import pytest

from hbis.io.records import ChannelInfo, load_test
from hbis.io.records import TestRecord as Record  # (not a pytest class)
from hbis.io.units import G
from hbis.signal import process_test

DT = 1e-3
T_REC = 60.0

#: (frequency Hz, friction offset d m, u0 m, release s, white noise mg, offset mg,
#:  offset change mg, seed)
CASES = [
    (0.55, 0.012, 0.100, 20.0, 1.8, 0.6, 0.15, 7),
    (0.45, 0.008, 0.080, 31.3, 1.0, -0.9, -0.2, 8),
    (0.70, 0.015, 0.120, 12.7, 2.8, 0.2, 0.1, 9),
    (0.60, 0.005, 0.060, 25.1, 2.2, 1.0, -0.05, 10),
]


def coulomb_oscillator(t, f_hz, d, u0, t_rel):
    """Exact displacement, velocity, acceleration of the released Coulomb oscillator."""
    w = 2 * np.pi * f_hz
    u = np.full_like(t, u0)
    v = np.zeros_like(t)
    a = np.zeros_like(t)
    tk, uk = t_rel, u0
    while abs(uk) > d:
        c = d * np.sign(uk)  # the friction offset points to the side the mass comes from
        m = (t >= tk) & (t < tk + np.pi / w)
        s = t[m] - tk
        u[m] = c + (uk - c) * np.cos(w * s)
        v[m] = -(uk - c) * w * np.sin(w * s)
        a[m] = -(uk - c) * w**2 * np.cos(w * s)
        uk, tk = 2 * c - uk, tk + np.pi / w
        u[t >= tk] = uk
    return u, v, a, tk, uk


def synthetic(case):
    """Raw channels (acceleration in g, displacement in m) and the exact motion."""
    f_hz, d, u0, t_rel, white, off, doff, seed = case
    rng = np.random.default_rng(seed)
    t = np.round(np.arange(0, T_REC, DT), 3)
    u, v, a, t_stop, u_res = coulomb_oscillator(t, f_hz, d, u0, t_rel)
    offset = 1e-3 * (off + doff / (1 + np.exp(-(t - t_rel - 1.3) / 0.2)))
    spikes = sum(25e-3 * np.exp(-np.maximum(t - ts, 0) / 0.01) * np.sin(2 * np.pi * 40 * (t - ts))
                 * (t >= ts) for ts in rng.uniform(1.0, t_rel - 1.0, 3))
    acc_g = a / G + 1e-3 * white * rng.standard_normal(t.size) + offset + spikes
    disp = u + 5e-5 * rng.standard_normal(t.size)
    return t, acc_g, disp, t_stop, u_res, np.max(np.abs(v))


def record_of(case, t, acc_g, disp, u_res) -> Record:
    return Record(
        test_id=f"c{case[-1]}", kind="release", dt=DT, time=t,
        channels={"B": ChannelInfo("acceleration", "g", 0), "D": ChannelInfo("displacement", "m", 0)},
        data={"B": acc_g * G, "D": disp}, u0_m=case[2], u_res_m=round(u_res, 4),
        push_force_kN=None, path=Path(f"c{case[-1]}.csv.gz"),
    )


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"seed{c[-1]}")
def test_window_and_fit_on_unseen_records(case):
    t, acc_g, disp, t_stop, u_res, v_peak = synthetic(case)
    p = process_test(record_of(case, t, acc_g, disp, u_res), story_heights_m=())
    t_rel = case[3]
    assert abs(p.t1 - t_rel) <= 0.01
    assert abs(p.t2_base - t_stop) <= 0.2
    assert p.e2 <= 0.02
    assert p.peaks()["B"]["vel_mps"] == pytest.approx(v_peak, rel=0.01)
    assert p.disp[0, -1] == pytest.approx(u_res, abs=1e-4)
    assert p.drift.shape == (0, p.time.size)


def test_unseen_record_through_the_loader(tmp_path):
    case = CASES[0]
    t, acc_g, disp, t_stop, u_res, _ = synthetic(case)
    rows = "\n".join(f"{ti:.3f},{ai:.6g},{di:.6g}" for ti, ai, di in zip(t, acc_g, disp))
    (tmp_path / "c1.csv.gz").write_bytes(gzip.compress(("time,B,D\n" + rows + "\n").encode()))
    side = {"test_id": "c1", "kind": "release", "sampling_rate_hz": 1000.0,
            "u0_m": case[2], "u_res_m": round(u_res, 4),
            "channels": {"B": {"quantity": "acceleration", "unit": "g", "level": 0},
                         "D": {"quantity": "displacement", "unit": "m", "level": 0}}}
    (tmp_path / "c1.json").write_text(json.dumps(side))
    direct = process_test(record_of(case, t, acc_g, disp, u_res), story_heights_m=())
    loaded = process_test(load_test(tmp_path / "c1.json"), story_heights_m=())
    # 6 significant digits in the CSV move nothing that matters
    assert loaded.t1 == direct.t1 and loaded.t2_base == direct.t2_base
    assert loaded.e2 == pytest.approx(direct.e2, rel=0.05)
