"""The loop's findings on the measured friction-damper records (fast and stable parts only).

Train on the six 36-lb sine tests, validate on the Kocaeli DBE stroke (issue 5). The full
``hbis diagnose`` run takes minutes and is reported in docs/loop.md; here only what takes a few
seconds: the diagnostic that points to the effect, and the backlash model the loop accepts first
(seeds 1–4 gave the same parameters to 5 digits).
"""

import numpy as np
import pytest

from conftest import shared_path
from hbis.io.records import load_device_test
from hbis.loop.diagnose import device_case, fit_device_model, force_residual, validate_fit
from hbis.loop.effects import DEVICE_EFFECTS, DataScales, DeviceModel
from hbis.loop.residuals import binned_residual, reversal_state

SINES = ("0.25Hz_1in", "0.5Hz_1in", "1Hz_1in", "1Hz_0.5in", "1Hz_1.5in", "2Hz_0.5in")


@pytest.fixture(scope="module")
def split():
    folder = shared_path("real", "friction_damper_brfd")
    train = [device_case(load_device_test(folder / f"d2_sine_{s}_36lb.json")) for s in SINES]
    validate = [device_case(load_device_test(folder / "d2_eq_KocaeliDBE_36lb.json"), hold_out=False)]
    return train, validate, DataScales.of([c.inp for c in train], [c.force for c in train])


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


def test_backlash_model_meets_the_heldout_target_from_the_stroke_alone(split):
    train, validate, scales = split
    backlash = next(e for e in DEVICE_EFFECTS if e.name == "backlash")
    coulomb = fit_device_model(DeviceModel(), train, scales, runs=1, max_evaluations=600)
    fit = fit_device_model(DeviceModel((backlash,)), train, scales, runs=1, max_evaluations=1500)
    v = validate_fit(fit, validate, scales)
    (err,) = v.errors.values()
    (err_unloaded,) = v.errors_unloaded.values()
    (err_coulomb,) = validate_fit(coulomb, validate, scales).errors.values()
    # measured: 38.1 % (initial state from the first 10 % of the record), 71.7 % started unloaded,
    # plain Coulomb 346 %; target of issue 5: <= 40 %
    assert err <= 40.0
    assert err_unloaded > 1.5 * err
    assert err_coulomb > 250.0
    # physical reading: backlash 2g ≈ 4.7 mm plus transition δ ≈ 4.8 mm ≈ 0.37 in after each reversal
    total = 2 * fit.params["gap_m"] + fit.params["transition_m"]
    assert 0.3 * 0.0254 < total < 0.5 * 0.0254
    (state,) = v.states.values()
    assert state["p0_m"] < -fit.params["gap_m"] * 0.8  # starts against the positive end of the backlash
