"""Readings of a fitted release effect: a velocity law whose transition speed the records never
reach is Coulomb friction plus a dashpot over them (reference: the exponential law against its
chord, computed here), a Maxwell branch that does not relax within the motion is a spring about the
released position; the loop states them for the effects it adds, at their final values."""

import json

import numpy as np
import pytest

from conftest import shared_path
from hbis.identify.datasets import isolation_data, load_processed
from hbis.loop.release.diagnose import common_lag, diagnose_release_data, record_scales
from hbis.loop.release.effects import AppliedEffect, RecordScales, model_effects, sensor_effects
from loop_injection import SPECIMENS, named, synthetic

EFFECTS = {e.name: e for e in model_effects()}
SCALES = RecordScales(peak_speed_mps=0.17, motion_s=2.8)


def test_a_velocity_law_below_its_transition_speed_is_a_dashpot_within_12_percent():
    # the largest gap between 1 - exp(-s) and its chord over [0, x], over the rise at x: the
    # bound the reading states, at x = v_peak / v_ref = 1
    s = np.linspace(0.0, 1.0, 100001)
    law = 1 - np.exp(-s)
    gap = np.max(law - s * law[-1]) / law[-1]
    assert gap == pytest.approx(0.123, abs=0.001)
    reads = EFFECTS["velocity_friction"].also_at
    assert set(reads({"mu_min_ratio": 0.5, "v_ref_mps": 1.01 * SCALES.peak_speed_mps}, SCALES)) == {"structure.damping"}
    assert reads({"mu_min_ratio": 0.5, "v_ref_mps": 0.99 * SCALES.peak_speed_mps}, SCALES) == {}
    assert reads({"mu_min_ratio": 1.0, "v_ref_mps": 1.0}, SCALES) == {}  # at its null: no law at all


def test_a_branch_that_does_not_relax_within_the_motion_is_a_memory_of_the_push():
    reads = EFFECTS["maxwell_rubber"].also_at
    assert set(reads({"stiffness_ratio": 0.05, "tau_s": 2.8}, SCALES)) == {"rubber.amplitude"}
    assert reads({"stiffness_ratio": 0.05, "tau_s": 2.7}, SCALES) == {}
    assert reads({"stiffness_ratio": 1e-5, "tau_s": 4.0}, SCALES) == {}  # no branch


@pytest.mark.parametrize("test_id", ["05", "09"])
def test_record_scales_are_the_fastest_slip_and_the_motion_of_the_truth(test_id):
    # reference: the simulator's own peak base speed and end of motion (truth.json); the motion
    # ends where the measured speed last exceeds V_STOP, which leaves out the final creep of the
    # base (0.15 s of test 09's 2.90 s): 7 % is the precision the reading of a branch needs
    folder = shared_path("augusta-twin-vfriction")
    truth = json.loads((folder / "truth.json").read_text())["tests"][test_id]["true_response"]
    (pr,) = load_processed(folder, [test_id])
    s = record_scales([isolation_data(pr)])
    assert s.peak_speed_mps == pytest.approx(truth["peak_base_velocity_mps"], rel=0.005)
    assert s.motion_s == pytest.approx(truth["motion_end_after_release_s"], rel=0.07)


@pytest.mark.slow
def test_large_linear_damping_on_the_light_building_is_named_as_a_reading_of_the_velocity_law():
    # velocity friction wins the held-out comparison by 0.08 pp, with v_ref above the records'
    # fastest slip: the diagnosis says "friction.velocity or structure.damping"
    base, data, start, truth = synthetic("structure.damping", "large", 3, SPECIMENS["light"])
    d = diagnose_release_data(base, data[:1], data[1:], start)
    assert named(d, "structure.damping"), [(c.name, c.status, c.reason) for c in d.candidates]
    out = d.as_dict()
    first = out["effects"][0]
    if first["family"] != "structure.damping":
        assert "structure.damping" in first["also_families"]
        assert any("fastest slip" in a["statement"] for a in out["ambiguous"])


def _lags(*lags_ms):
    effects = sensor_effects(["GFL-25X", "1FL-25X", "2FL-25X", "3FL-X"])
    gl = [e for e in effects if e.family == "sensor.gain_lag"]
    return [AppliedEffect(e, {"gain": 1.0, "lag_s": 1e-3 * t}) for e, t in zip(gl, lags_ms)]


def test_the_same_lag_on_several_channels_reads_as_one_time_shift_of_the_record():
    # the lags the loop fitted on the breakaway twin sampled at 200 Hz (docs/loop_release.md):
    # 6.67, 5.98 and 6.50 ms, within half a 5-ms interval of each other
    assert set(common_lag(_lags(6.67, 5.98, 6.50), 0.005)) == {"record.timing"}
    assert "1.20 to 1.33 sampling intervals" in common_lag(_lags(6.67, 5.98, 6.50), 0.005)["record.timing"]
    # at 1 kHz the same lags differ by more than half an interval: sensors of their own
    assert common_lag(_lags(6.67, 5.98, 6.50), 0.001) == {}
    assert common_lag(_lags(2.0, 6.0), 0.005) == {}  # spread larger than half the smallest lag
    assert common_lag(_lags(2.4, -2.4), 0.005) == {}  # opposite signs
    assert common_lag(_lags(6.5), 0.005) == {}  # one channel: a sensor
    assert common_lag(_lags(0.0, 0.0), 0.005) == {}  # gains only
