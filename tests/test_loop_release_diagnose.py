"""The release-test loop: injected effects are named, clean data gets nothing, the vfriction twin.

Injection tests: two release tests (different amplitude and rubber stiffness, as the twins) are
simulated by the engine from a declared model (the twins' superstructure, one test's isolation)
with one library effect injected, noise like the twins' is added (accelerometers 2 mg white,
displacement 0.05 mm, velocity 1e-4 m/s, push force 0.5 %), and the loop runs from perturbed
stage-1 starts. It must add the injected effect and nothing else. A second rubber group is
ranked first by the probes but not reliably accepted (docs/loop_release.md): it is tested for its
rank only.
"""

import json

import numpy as np
import pytest

from conftest import shared_path
from hbis.identify.datasets import IsolationData
from hbis.identify.stage1 import IsolationParameters
from hbis.identify.stage2 import ModalSuperstructure
from hbis.loop.release.diagnose import BaseModel, default_split, diagnose_release, diagnose_release_data
from hbis.engine import Release
from hbis.loop.release.effects import AppliedEffect, release_library, simulate_channels

#: Declared superstructure of the Augusta twins (truth.json "declared_model", at 2400 t).
SS = ModalSuperstructure(np.array([733.3, 589.5, 279.6]), np.array([4.1, 12.8, 19.9]),
                         np.array([0.0352, 0.0697, 0.028]),
                         np.array([[0.452, -0.713, 0.638], [0.812, -0.09, -1.026], [1.0, 1.0, 1.0]]))
CHANNELS = ("GFL-25X", "1FL-25X", "2FL-25X", "3FL-X")
N = 13_900.0
#: Two tests: (id, u0 [m], k0, k1 [kN/m per bearing], Q [kN], mu, zeta) at m = 2400 t.
TESTS = (("A", 0.105, 2116.0, 600.0, 40.2, 0.0113, 0.005), ("B", 0.09, 2350.0, 640.0, 38.0, 0.0105, 0.005))
M = 2400.0
DT = 0.002
SAMPLES = 1600


def _library():
    return {e.name: e for e in release_library(("u_b", "v_b") + CHANNELS)}


def _synthetic(effect_name, values, seed):
    rng = np.random.default_rng(seed)
    base = BaseModel(SS, 1.0)
    applied = [AppliedEffect(_library()[effect_name], values)] if effect_name else []
    data, start = [], {}
    for tid, u0, k0, k1, Q, mu, zeta in TESTS:
        iso = IsolationParameters(k0 / M, k1 / M, Q / M, mu * N / M, zeta, m=M)
        b = base.building(iso, applied)
        levels = {f"{q}{i}": (q, i) for q in ("disp", "vel", "acc") for i in range(4)}
        ch = simulate_channels([b], u0, DT, SAMPLES, levels)
        sim = {name: ch[name][0] for name in levels}
        names = {"disp0": "u_b", "vel0": "v_b", **{f"acc{i}": c for i, c in enumerate(CHANNELS)}}
        for a in applied:
            if a.effect.sense is not None:
                inv = {v: k for k, v in names.items()}
                sensed = a.effect.sense({n: sim[inv[n]][None] for n in names.values()}, a.values, DT)
                sim.update({inv[n]: x[0] for n, x in sensed.items()})
        disp = np.vstack([sim[f"disp{i}"] for i in range(4)])
        vel = np.vstack([sim[f"vel{i}"] for i in range(4)])
        acc = np.vstack([sim[f"acc{i}"] for i in range(4)])
        disp[0] += 5e-5 * rng.standard_normal(SAMPLES)
        vel[0] += 1e-4 * rng.standard_normal(SAMPLES)
        acc += 2e-3 * 9.80665 * rng.standard_normal(acc.shape)
        push = Release(u0).push_force(b) * (1 + 0.005 * rng.standard_normal())
        data.append(IsolationData(tid, DT, disp, vel, acc, u0, push, CHANNELS))
        wrong = np.array([1.05, 0.95, 1.05, 0.95, 1.0])
        r = np.array([k0 / M, k1 / M, Q / M, mu * N / M, 0.01]) * wrong
        start[tid] = IsolationParameters(*r, m=0.97 * M)
    return base, data, start


def _diagnose(effect_name, values, seed=3):
    base, data, start = _synthetic(effect_name, values, seed)
    return diagnose_release_data(base, data[:1], data[1:], start)


INJECTED = {
    "velocity_friction": {"mu_min_ratio": 0.4, "v_ref_mps": 0.03},
    "breakaway_friction": {"mu_static_ratio": 1.8},
    "appendage": {"mass_ratio": 0.03, "freq_hz": 2.5, "zeta_a": 0.02},
    "gain:u_b": {"gain": 1.08},
    "lag:GFL-25X": {"lag_s": 0.008},
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(INJECTED))
def test_injected_effect_is_named_and_no_other(name):
    d = _diagnose(name, INJECTED[name])
    added = [a.effect.name for a in d.effects]
    assert added == [name], [(c.name, c.score, c.decision) for c in d.candidates]
    assert d.heldout_error_after < d.heldout_error_before


@pytest.mark.slow
def test_injected_second_rubber_ranks_first_and_nothing_is_added_instead():
    d = _diagnose("second_rubber", {"fraction": 0.35, "uy_ratio": 0.25})
    first = max((c for c in d.candidates if c.round == 1), key=lambda c: c.score)
    assert first.name == "second_rubber"
    assert [a.effect.name for a in d.effects] in ([], ["second_rubber"])


@pytest.mark.slow
def test_clean_synthetic_data_gets_nothing():
    d = _diagnose(None, {})
    assert [a.effect.name for a in d.effects] == [], [(c.name, c.decision) for c in d.candidates]
    # each test's own rubber stiffness (amplitude dependence): k0/m within 1 % of the declared one
    k0 = {t[0]: t[2] / M for t in TESTS}
    for tid, value in zip(d.amplitude["tests"], d.amplitude["k0_m"]):
        assert value == pytest.approx(k0[tid], rel=0.01)
    assert d.amplitude["slope_log_k0_log_u0"] < 0


def test_default_split_trains_on_the_largest_push():
    u0 = {"09": 0.1011, "05": 0.1088, "06": 0.1166}
    assert default_split(u0, None, None) == (["06"], ["05"])
    assert default_split(u0, None, ["09"]) == (["05", "06"], ["09"])
    assert default_split(u0, ["09"], None) == (["09"], ["05", "06"])


@pytest.fixture(scope="module")
def vfriction():
    folder = shared_path("augusta-twin-vfriction")
    truth = json.loads((folder / "truth.json").read_text())["undeclared_effect"]
    return diagnose_release(folder), truth


@pytest.mark.slow
def test_vfriction_twin_finds_the_velocity_friction(vfriction):
    d, truth = vfriction
    assert [a.effect.name for a in d.effects] == [truth["kind"].replace("-", "_")]
    (held,) = d.heldout_before
    for ch in ("u_b", "v_b"):
        assert d.heldout_after[held][ch] <= 0.5 * d.heldout_before[held][ch], ch
    # the mean falls to the accelerometers' noise floor (test 09: 5.25 %, docs/loop_release.md)
    assert d.heldout_error_after <= 0.8 * d.heldout_error_before


@pytest.mark.slow
def test_vfriction_twin_parameters_within_25_percent_of_the_truth(vfriction):
    d, truth = vfriction
    (vf,) = d.effects
    for iso in d.final.isolation.values():
        mu_max = iso.muN_m * iso.m / iso.N
        found = {"mu_max": mu_max, "mu_min": vf.values["mu_min_ratio"] * mu_max, "v_ref": vf.values["v_ref_mps"]}
        for k, v in found.items():
            assert abs(v / truth[k] - 1) <= 0.25, (k, v, truth[k])


@pytest.mark.slow
def test_vfriction_twin_heldout_mean_falls_by_40_percent_from_the_identified_model(vfriction):
    # before = the identified model the loop is handed (stage 1, stage 2, λ; nothing refitted),
    # measured 9.32 % on test 09 (u_b 1.10, v_b 2.27) → 5.32 % (u_b 0.22, v_b 0.34); after = the augmented
    # model, refitted
    d, _ = vfriction
    (held,) = d.heldout_before
    assert d.heldout_error_after <= 0.6 * d.heldout_identified_error
    for ch in ("u_b", "v_b"):
        assert d.heldout_after[held][ch] <= 0.5 * d.identified[held][ch], ch
    # the identified model is the worse of the two befores: refitting the base alone helps a little
    assert d.heldout_error_before <= d.heldout_identified_error


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="measured: held-out mean 8.21 → 5.32–5.44 % (−35 %): the six-channel base fit "
                   "is already at 8.2 % and the accelerometer noise alone gives 5.25 % on test 09, so −40 % is "
                   "out of reach on this measure (docs/loop_release.md)")
def test_vfriction_twin_heldout_mean_falls_by_40_percent_from_the_refitted_base(vfriction):
    d, _ = vfriction
    assert d.heldout_error_after <= 0.6 * d.heldout_error_before


@pytest.mark.slow
def test_twin_without_missing_effect_gets_nothing():
    # min_score=0: the two best-scoring candidates are refitted and judged on the held-out test
    # even though they remove almost nothing, so that the 0.1-pp statement is tested, not assumed
    d = diagnose_release(shared_path("augusta-twin"), min_score=0.0)
    assert [a.effect.name for a in d.effects] == []
    judged = [c for c in d.candidates if c.heldout_error is not None]
    assert len(judged) == 2
    for c in judged:
        assert c.heldout_error >= d.heldout_error_before - 0.1, (c.name, c.heldout_error)
