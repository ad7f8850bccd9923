"""The chain on a record it has never seen: a Coulomb oscillator with closed-form motion.

An independent check of the automatic window and the baseline fitting: one level
only, a sudden (step) release, spikes before it, another noise level and offsets,
written to disk and read back through the loader.  The exact motion is known in
closed form: half-cycles u = ±d + (u_k ∓ d) cos ω(t − t_k) with d = μg/ω², each
reversal moving the centre, until |u_k| ≤ d and the mass sticks.
"""

from __future__ import annotations

import gzip
import json

import numpy as np
import pytest

from hbis.io.records import load_test
from hbis.io.units import G
from hbis.signal import process_test

DT = 1e-3
W = 2 * np.pi * 0.55  # rad/s
D = 0.012  # friction offset mu*g/w^2 (m)
U0, T_REL, T_REC = 0.1, 20.0, 60.0


def coulomb_oscillator(t):
    """Exact displacement, velocity, acceleration of the released Coulomb oscillator."""
    u = np.full_like(t, U0)
    v = np.zeros_like(t)
    a = np.zeros_like(t)
    tk, uk = T_REL, U0
    while abs(uk) > D:
        c = D * np.sign(uk)  # friction opposes the motion towards the origin
        half = np.pi / W
        m = (t >= tk) & (t < tk + half)
        s = t[m] - tk
        u[m] = c + (uk - c) * np.cos(W * s)
        v[m] = -(uk - c) * W * np.sin(W * s)
        a[m] = -(uk - c) * W**2 * np.cos(W * s)
        uk, tk = 2 * c - uk, tk + half
        u[t >= tk] = uk
    return u, v, a, tk, uk


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    rng = np.random.default_rng(7)
    t = np.round(np.arange(0, T_REC, DT), 3)
    u, v, a, t_stop, u_res = coulomb_oscillator(t)
    noise = 1.8e-3 * rng.standard_normal(t.size)  # g
    offset = 0.6e-3 + 0.15e-3 / (1 + np.exp(-(t - 22.3) / 0.2))
    spikes = sum(25e-3 * np.exp(-np.maximum(t - ts, 0) / 0.01) * np.sin(2 * np.pi * 40 * (t - ts))
                 * (t >= ts) for ts in (8.3, 13.1, 17.7))
    acc_g = a / G + noise + offset + spikes
    disp = u + 5e-5 * rng.standard_normal(t.size)
    folder = tmp_path_factory.mktemp("coulomb")
    rows = "\n".join(f"{ti:.3f},{ai:.6g},{di:.6g}" for ti, ai, di in zip(t, acc_g, disp))
    (folder / "c1.csv.gz").write_bytes(gzip.compress(("time,B,D\n" + rows + "\n").encode()))
    side = {"test_id": "c1", "kind": "release", "sampling_rate_hz": 1000.0,
            "u0_m": U0, "u_res_m": round(u_res, 4),
            "channels": {"B": {"quantity": "acceleration", "unit": "g", "level": 0},
                         "D": {"quantity": "displacement", "unit": "m", "level": 0}}}
    (folder / "c1.json").write_text(json.dumps(side))
    return load_test(folder / "c1.json"), t_stop, u_res, np.max(np.abs(v))


def test_window_and_fit_on_an_unseen_record(record):
    rec, t_stop, u_res, v_peak = record
    p = process_test(rec, story_heights_m=())
    assert abs(p.t1 - T_REL) <= 0.01
    assert abs(p.t2_base - t_stop) <= 0.2
    assert p.e2 <= 0.02
    assert p.peaks()["B"]["vel_mps"] == pytest.approx(v_peak, rel=0.01)
    assert p.disp[0, -1] == pytest.approx(u_res, abs=1e-4)
    assert p.drift.shape == (0, p.time.size)
