"""The loop on synthetic device data with a known injected effect (and without one).

The data are generated with :func:`hbis.loop.device_models.device_force` (an asymmetric Coulomb
slider plus one effect), with white force noise of 3 % of the force RMS; two training strokes
(an amplitude-ramped sine and a band-limited random stroke) and one validation stroke. The loop
must name the injected effect and no other, land its parameters near the truth (tolerances below),
and bring the held-out error down to the noise; without an effect it must add nothing.
"""

import numpy as np
import pytest

from hbis.loop.device_models import DeviceInput, device_force
from hbis.loop.diagnose import DeviceCase, diagnose_device, holdout_mask

DT = 1 / 256
NOISE = 0.03
BASE = {"F_pos_kN": 3.0, "F_neg_kN": 4.0}


def stroke(kind: str, seed: int) -> np.ndarray:
    t = np.arange(0, 12, DT)
    if kind == "sine":
        amp = 0.02 * np.minimum(1, np.minimum(t, t[-1] - t) / 3) + 0.002
        return amp * np.sin(2 * np.pi * 0.5 * t)
    rng = np.random.default_rng(seed)
    f = np.fft.rfftfreq(t.size, DT)
    spec = (rng.normal(size=f.size) + 1j * rng.normal(size=f.size)) * ((f > 0.2) & (f < 2))
    u = np.fft.irfft(spec, t.size)
    return 0.012 * u / np.abs(u).max()


def synthetic(truth: dict, seed: int = 0):
    rng = np.random.default_rng(seed)
    cases = []
    for i, (kind, s) in enumerate([("sine", 0), ("random", 1), ("random", 2)]):
        inp = DeviceInput(stroke(kind, s), DT)
        F = device_force(truth, inp)[0]
        F = F + NOISE * np.sqrt(np.mean(F**2)) * rng.normal(size=F.size)
        mask = holdout_mask(inp.n) if i < 2 else np.ones(inp.n, dtype=bool)
        cases.append(DeviceCase(f"{kind}{s}", inp, F, mask))
    return cases[:2], cases[2:]


INJECTED = {
    "viscous": {"c_kNs_per_m": 40.0},
    "backlash": {"transition_m": 0.003, "gap_m": 0.002},
    "parallel_spring": {"k_par_kN_per_m": 100.0},
    "stribeck": {"stribeck_dF_kN": 1.0, "stribeck_vs_m_per_s": 0.01},
}


@pytest.mark.parametrize("effect", sorted(INJECTED))
def test_loop_names_the_injected_effect_and_no_other(effect):
    truth = {**BASE, **INJECTED[effect]}
    train, validate = synthetic(truth)
    d = diagnose_device(train, validate, runs=1, max_evaluations=600, top_k=3)
    assert [e.name for e in d.effects] == [effect]
    for name, value in truth.items():  # 3 % noise on 9000 samples: parameters within 5 %
        assert d.final.params[name] == pytest.approx(value, rel=0.05), name
    # held-out error down to the noise level (3 %) within 0.3 percentage point
    assert d.heldout_error_after < 100 * NOISE + 0.3
    assert d.heldout_error_before > 2 * d.heldout_error_after
    assert any(c.name == effect and c.decision.startswith("accepted") for c in d.candidates)


def test_loop_adds_nothing_to_data_without_an_extra_effect():
    train, validate = synthetic(BASE, seed=3)
    d = diagnose_device(train, validate, runs=1, max_evaluations=600, top_k=3)
    assert d.effects == ()
    assert d.heldout_error_after == d.heldout_error_before
    assert all(not c.decision.startswith("accepted") for c in d.candidates)
    assert d.final.params["F_pos_kN"] == pytest.approx(3.0, rel=0.01)
