"""The loop's findings on the measured friction-damper records.

Train on the six 36-lb sine tests, validate on the Kocaeli DBE stroke: one run of
:func:`hbis.loop.device.diagnose_device_dataset` shared by the tests (about a minute), its model
chosen by leave-one-record-out cross-validation over the sines only. The figures asserted are
the ones measured (docs/loop.md), compared with the baselines, which are independent fits.
"""

import numpy as np
import pytest

from conftest import shared_path
from hbis.io.records import load_device_test
from hbis.loop.core import FAMILIES
from hbis.loop.diagnose import device_case, fit_device_model, force_residual
from hbis.loop.effects import DataScales, DeviceModel
from hbis.loop.residuals import binned_residual, reversal_state

SINES = tuple(f"d2_sine_{s}_36lb" for s in ("0.25Hz_1in", "0.5Hz_1in", "1Hz_1in", "1Hz_0.5in", "1Hz_1.5in",
                                              "2Hz_0.5in"))
QUAKE = "d2_eq_KocaeliDBE_36lb"


@pytest.fixture(scope="module")
def split():
    folder = shared_path("real", "friction_damper_brfd")
    train = [device_case(load_device_test(folder / f"{s}.json")) for s in SINES]
    validate = [device_case(load_device_test(folder / f"{QUAKE}.json"))]
    return train, validate, DataScales.of([c.inp for c in train], [c.force for c in train])


@pytest.fixture(scope="module")
def sines_to_quake():
    from hbis.loop.device import diagnose_device_dataset

    folder = shared_path("real", "friction_damper_brfd")
    return diagnose_device_dataset(folder, train=SINES, validate=[QUAKE], progress=False)


def test_coulomb_residual_lives_in_the_distance_since_reversal(split):
    train, _, scales = split
    fit = fit_device_model(DeviceModel(), train, scales, runs=1, max_evaluations=600)
    r = np.concatenate([force_residual(fit.model, fit.params, c) for c in train])
    st = [reversal_state(c.inp.u, c.inp.dt) for c in train]
    d = np.concatenate([s.direction for s in st])
    eta = {name: binned_residual(name, np.concatenate([getattr(s, name) for s in st]), r * d).explained
           for name in ("distance_since", "time_since", "v")}
    # measured: 0.83, 0.53, 0.16 — a rate-independent transition after each reversal
    assert eta["distance_since"] > 0.7
    assert eta["distance_since"] > eta["time_since"] + 0.15 > eta["v"] + 0.15


def test_chosen_model_beats_every_baseline_on_the_held_out_earthquake(sines_to_quake):
    r = sines_to_quake
    d = r.diagnosis
    label = d.final.model.label()
    err = d.validate_errors[label][QUAKE]
    base = {b.fit.model.label(): b.validate_errors[QUAKE] for b in r.baselines}
    assert set(base) == {"coulomb", "coulomb+viscous", "coulomb+bouc_wen", "coulomb+lugre", "coulomb+dahl"}
    # measured (docs/loop.md): coulomb+lugre+backlash 59.0 %; baselines Coulomb 357, + viscous 270,
    # Bouc-Wen 75.9, LuGre 78.0, Dahl 77.6 % (each fitted, cross-validated and state-estimated the
    # same way, independently of the loop)
    assert label == "coulomb+lugre+backlash"
    assert err <= 59.5
    for name, e in base.items():
        assert err < e - 15.0, name  # the closest baseline (Bouc-Wen) is 16.9 pp behind
    assert base["coulomb+bouc_wen"] > 75.0 and base["coulomb"] > 300.0
    assert r.beats_baselines() == {QUAKE: True}
    # the backlash is found, and the quake starts with the linkage engaged (state from its first 10 %)
    assert "backlash" in label
    assert 1.0 <= d.validate_states[label][QUAKE]["s0"] <= 2.0


def test_json_names_families_and_never_ranks_a_negative_probe(sines_to_quake):
    out = sines_to_quake.as_dict()
    for item in out["effects"] + out["candidates"] + [out["base"]]:
        assert item["family"] in FAMILIES
    assert all(c["status"] == "optimiser failure" for c in out["candidates"]
               if c["score"] is not None and c["score"] < 0)
    # the cores nest in the slider: only Bouc-Wen (not rigid at its stiffest) may fail a probe
    assert {c["name"] for c in out["candidates"] if c["status"] == "optimiser failure"} <= {"bouc_wen"}
    assert len(out["unexplained"]["text"]) <= 40  # one screen
    assert any("fast force collapse" in line for line in out["unexplained"]["text"])
