"""The loop on synthetic device data with a known injected effect (and without one).

The data are generated with :func:`hbis.loop.device_models.device_force` (an asymmetric Coulomb
slider plus one effect), with white force noise of 3 % of the force RMS; two training strokes
(an amplitude-ramped sine and a band-limited random stroke) and one validation stroke. The loop
must name the injected effect and no other, land its parameters near the truth (tolerances below),
and bring the held-out error down to the noise; without an effect it must add nothing. Every
probe starts from the effect's null value, so no probe may end above the model it started from,
and the validation record never enters a decision.
"""

import re

import numpy as np
import pytest

from hbis.loop.device_models import DeviceInput, device_force
from hbis.loop.core import FAMILIES
from hbis.loop.diagnose import DeviceCase, diagnose_device, fit_device_model, holdout_mask, probe_effect
from hbis.loop.effects import DEVICE_EFFECTS, DataScales, DeviceModel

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
    "backlash": {"gap_m": 0.002},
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
    assert any(c.name == effect and c.status == "accepted" for c in d.candidates)
    assert all(c.family in FAMILIES for c in d.candidates)
    # probes start at the current optimum with the effect at its null value: never negative
    # (Bouc–Wen excepted: its stiffest yield stroke, 0.3 % of the peak stroke, is not a rigid slider)
    assert all(c.score >= 0 for c in d.candidates if c.score is not None and c.name != "bouc_wen")
    assert all(c.status != "optimiser failure" for c in d.candidates if c.name != "bouc_wen")


def test_loop_adds_nothing_to_data_without_an_extra_effect():
    train, validate = synthetic(BASE, seed=3)
    d = diagnose_device(train, validate, runs=1, max_evaluations=600, top_k=3)
    assert d.effects == ()
    assert d.heldout_error_after == d.heldout_error_before
    assert all(c.status != "accepted" for c in d.candidates)
    assert d.final.params["F_pos_kN"] == pytest.approx(3.0, rel=0.01)


def test_every_probe_starts_at_the_current_fit_and_cannot_end_above_it():
    train, _ = synthetic({**BASE, **INJECTED["viscous"]})
    scales = DataScales.of([c.inp for c in train], [c.force for c in train])
    fit = fit_device_model(DeviceModel(), train, scales, runs=1, max_evaluations=400)
    scores = {}
    for e in DEVICE_EFFECTS:
        if e.name == "bouc_wen":  # not nested in a rigid slider (effects._BW_STIFF)
            continue
        sse, _ = probe_effect(fit, e, train, scales)
        assert sse <= fit.sse_fit * (1 + 1e-9), e.name
        scores[e.name] = 1 - sse / fit.sse_fit
    # the injected effect removes a clear share of the misfit (measured 0.34: the slip levels stay
    # at the Coulomb fit's, which absorbed part of the viscous force), effects absent from the
    # data next to nothing
    assert scores["viscous"] > 0.3
    assert scores["force_offset"] < 0.01 and scores["sensor_lag"] < 0.05


def test_the_validation_record_never_enters_a_decision():
    """Same selection, same parameters, same candidate records whether the validation record holds
    the measured force or noise: only its reported error changes."""
    train, validate = synthetic({**BASE, **INJECTED["backlash"]})
    noise = [DeviceCase(c.name, c.inp, np.random.default_rng(9).normal(size=c.force.size), c.fit_mask)
             for c in validate]
    a = diagnose_device(train, validate, runs=1, max_evaluations=600, top_k=2)
    b = diagnose_device(train, noise, runs=1, max_evaluations=600, top_k=2)
    assert a.final.model.label() == b.final.model.label()
    assert a.final.params == b.final.params
    assert a.candidates == b.candidates
    assert a.heldout_error_after < 5.0  # the noise is 3 %
    assert b.heldout_error_after > 50.0  # scored on noise: the only thing that changes


def test_split_given_train_validates_the_rest_even_the_least_periodic_stroke():
    # given --train alone, validate is the rest; the default rule (least periodic stroke held
    # out) only applies when neither list is given
    from types import SimpleNamespace

    import numpy as np

    from hbis.loop.device import split_tests

    t = np.linspace(0, 10, 2000)
    records = {"sine": SimpleNamespace(stroke_m=np.sin(2 * np.pi * t)),
               "noise": SimpleNamespace(stroke_m=np.random.default_rng(0).standard_normal(t.size))}
    assert split_tests(records, None, None) == (["sine"], ["noise"])
    assert split_tests(records, ["noise"], None) == (["noise"], ["sine"])
    assert split_tests(records, None, ["sine"]) == (["noise"], ["sine"])


def test_a_record_of_another_operating_condition_is_a_finding():
    """A training record at a tenth of the others' force (another band tension) is predicted ten
    times too strong by the model fitted to the others: a finding naming it, with its force level
    0.1 of the model's (least squares; tolerance 0.02 for the 3 % noise and a fit it barely
    weighs); the records of the one condition give none."""
    train, validate = synthetic(BASE, seed=5)
    c = train[1]
    low = DeviceCase("weak", c.inp, 0.1 * c.force, c.fit_mask)
    d = diagnose_device([*train, low], validate, runs=1, max_evaluations=600, top_k=2, max_rounds=1)
    assert [f.what for f in d.findings] == ["weak"]
    assert d.findings[0].stage == "records"
    gain = float(re.search(r"its force is ([0-9.]+) times", d.findings[0].detail).group(1))
    assert gain == pytest.approx(0.1, abs=0.02)
    clean = diagnose_device(train, validate, runs=1, max_evaluations=600, top_k=2, max_rounds=1)
    assert clean.findings == ()
