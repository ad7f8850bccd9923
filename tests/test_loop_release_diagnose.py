"""The release-test loop on synthetic data (:mod:`loop_injection`): injected effects of every family
are named (by family), clean data gets nothing, no probe ever scores below zero, and the loop
goes on where a stage cannot fit (the public twins: tests/test_loop_release_twins.py)."""

import dataclasses

import numpy as np
import pytest

from hbis.loop.core import FAMILIES
from hbis.loop.release.diagnose import (
    ModelFit,
    ReleaseProblem,
    ReleaseSettings,
    bound_findings,
    default_split,
    diagnose_release_data,
    fit_model,
    heldout_errors,
    shape_finding,
)
from hbis.errors import ModelError
from hbis.loop.core import AcceptanceRule
from hbis.loop.release.effects import (AppliedEffect, model_effects, release_library, sensor_effects,
                                      superstructure_scale)
from hbis.loop.release.pointer import phases
from hbis.loop.release.residuals import compared_channels
from loop_injection import AUGUSTA, SPECIMENS, named, no_negative_probe, synthetic


def _diagnose(family, size="medium", seed=3, specimen=AUGUSTA, library=None, **settings):
    base, data, start, truth = synthetic(family, size, seed, specimen)
    return diagnose_release_data(base, data[:1], data[1:], start, library=library,
                                 settings=ReleaseSettings(**settings)), truth


#: (family, size) of injections the loop names today on the Augusta building: every family at the
#: medium size but two Maxwell branches and linear bearing damping (both named at the large size)
#: and a displacement offset; the whole table is measured in docs/loop_release.md by
#: solvers_bench/loop_injection.py.
NAMED_TODAY = (("friction.velocity", "medium"), ("friction.breakaway", "medium"),
               ("rubber.smooth_hysteresis", "medium"), ("rubber.stiffening", "medium"), ("sensor.gain_lag", "medium"),
               ("structure.dof", "medium"), ("structure.damping", "large"), ("rubber.viscoelastic", "large"))


@pytest.mark.slow
@pytest.mark.parametrize("family, size", NAMED_TODAY)
def test_injected_family_is_named_first(family, size):
    # the injected form is another law of the family (or random parameters of it); the first
    # round decides the first effect (later rounds are checked on the twins)
    d, truth = _diagnose(family, size, max_rounds=1)
    assert named(d, family), ([(c.name, c.family, c.score, c.status, c.reason) for c in d.candidates], truth)
    assert d.heldout_error_after < d.heldout_error_before
    no_negative_probe(d)
    out = d.as_dict()
    assert out["effects"][0]["family"] in FAMILIES and all(c["family"] for c in out["candidates"])


@pytest.mark.slow
@pytest.mark.parametrize("specimen", sorted(SPECIMENS))
def test_clean_synthetic_data_gets_nothing(specimen):
    # the Augusta twins' building, and another one (half the mass, a softer frame, other rubber,
    # friction and pushes): nothing in the loop may be set for the first
    spec = SPECIMENS[specimen]
    d, _ = _diagnose(None, specimen=spec)
    assert [a.effect.name for a in d.effects] == [], [(c.name, c.status, c.reason) for c in d.candidates]
    no_negative_probe(d)
    # the per-test rubber stiffness of the two tests (declared per bearing, over the building
    # mass): recovered within 1 %, and it falls with the amplitude here (A pushed further)
    k0 = {tid: k / spec.mass_t for tid, _, k, *_ in spec.tests}
    for tid, value in zip(d.amplitude["tests"], d.amplitude["k0_m"]):
        assert value == pytest.approx(k0[tid], rel=0.01)
    assert d.amplitude["slope_log_k0_log_u0"] < 0


def test_a_fit_reevaluated_from_its_own_isolation_gives_its_own_error():
    # breakaway: the push holds the sliders at their static limit, where a mass rescaled by
    # round-off gives another slip onset; a fitted mass is kept (BaseModel.scaled is idempotent)
    base, data, start, _ = synthetic("friction.breakaway", "medium", 3)
    brk = next(e for e in model_effects() if e.name == "breakaway_friction")
    effects = (AppliedEffect(superstructure_scale(), {"scale": 1.0}), AppliedEffect(brk, {"mu_static_ratio": 1.6}))
    fit = fit_model(base, data[:1], effects, start, max_evaluations=60)
    again = fit_model(base, data[:1], fit.effects, fit.isolation, max_evaluations=0)
    assert again.total_sse == fit.total_sse
    iso = fit.isolation[data[0].test_id]
    assert base.scaled(iso, fit.effects, data[0]) is iso


def test_the_loop_refits_stage_2s_first_mode_damping_and_adds_no_effect():
    # stage 2 reads ζ1 from a 2-s window where the noise moves it by ~10 % (docs/loop_release.md);
    # clean data on a base whose ζ1 is 0.75 of the generator's: the loop accepts the refinement
    # (a finding, not an effect) with the generator's ζ1 back (the injected 1/0.75 = 1.333) within
    # 5 %, and adds nothing else
    base, data, start, _ = synthetic(None, "medium", 3)
    ss = base.superstructure
    off = dataclasses.replace(base, superstructure=dataclasses.replace(ss, damping=ss.damping * [0.75, 1.0, 1.0]))
    d = diagnose_release_data(off, data[:1], data[1:], start)
    assert d.effects == (), [(c.name, c.status) for c in d.candidates]
    (refit,) = [a for a in d.final.effects if a.effect.name == "superstructure_damping"]
    assert refit.values["zeta1_factor"] == pytest.approx(1 / 0.75, rel=0.05)
    assert any(f.what == "zeta1" for f in d.findings)
    no_negative_probe(d)


def test_an_offset_must_show_in_every_phase_of_the_record():
    # a clean synthetic test and the base model fitted to it; a 5 mm u_b offset added to the
    # record over its whole length passes the check, the same offset after the stop only does not
    # (the release phase is clean), and other families are not checked
    base, data, start, _ = synthetic(None, "medium", 3)
    d = data[0]
    offset = next(e for e in release_library(compared_channels(d)) if e.name == "offset:u_b")
    fit = fit_model(base, [d], (AppliedEffect(superstructure_scale(), {"scale": 1.0}),), start, max_evaluations=400)
    after = phases(d.vel[0], d.dt)["after the stop"]
    for where, expected in ((np.ones_like(after), None), (after, "release")):
        disp = d.disp.copy()
        disp[0] += 0.005 * where
        shifted = dataclasses.replace(d, disp=disp)
        problem = ReleaseProblem(base, [shifted], [], start, (offset,), ReleaseSettings(), fit)
        why = problem.signature(fit, offset, {"offset": 0.005})
        assert (why is None) if expected is None else (expected in why), why
        assert problem.signature(fit, next(e for e in release_library(compared_channels(d))
                                           if e.name == "gain_lag:u_b"), {"gain": 1.1, "lag_s": 0.0}) is None


def test_default_split_trains_on_the_largest_push():
    u0 = {"09": 0.1011, "05": 0.1088, "06": 0.1166}
    assert default_split(u0, None, None) == (["06"], ["05"])
    assert default_split(u0, None, ["09"]) == (["05", "06"], ["09"])
    assert default_split(u0, ["09"], None) == (["09"], ["05", "06"])


@pytest.mark.slow
def test_the_loop_on_a_cluster_address_equals_the_serial_loop():
    # the loop's refits on a two-thread worker reached by its address: every candidate's fitness is
    # independent of the batch it is evaluated in, so every decision and error is the same, to the bit
    # (for any budget and candidates: one isolation effect, one added DOF, one sensor effect)
    distributed = pytest.importorskip("dask.distributed")
    names = {"breakaway_friction", "dof:roof", "gain_lag:3FL-X"}
    library = [e for e in release_library(compared_channels(synthetic(None)[1][0])) if e.name in names]
    assert {e.name for e in library} == names
    budgets = dict(probe_scan=16, probe_evaluations=100, fit_evaluations=200, heldout_evaluations=100)
    serial, _ = _diagnose(None, library=library, **budgets)
    with distributed.LocalCluster(processes=False, n_workers=1, threads_per_worker=2, dashboard_address=None,
                                  scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}) as cluster:
        remote, _ = _diagnose(None, scheduler=cluster.scheduler_address, library=library, **budgets)
    assert remote.heldout_error_before == serial.heldout_error_before
    assert remote.final.errors == serial.final.errors
    assert [(c.name, c.status, c.score) for c in remote.candidates] == [(c.name, c.status, c.score)
                                                                      for c in serial.candidates]


def test_floors_heavier_than_a_tests_mass_are_cut_and_reported():
    # a synthesis λ of 1.6 puts 1.6 × 1602.4 t on the floors of a building whose push forces give
    # about 2400 t: the loop does not stop, it cuts λ per test to 95 % of that test's mass over the
    # floors (by hand: 0.95 × 2328 / 1602.4 = 1.380 at the stage-1 start of 0.97 × 2400 t) and
    # reports it as a finding of the synthesis
    base, data, start, _ = synthetic(None, "medium", 3)
    heavy = dataclasses.replace(base, lam=1.6)
    d = diagnose_release_data(heavy, data[:1], data[1:], start,
                              settings=ReleaseSettings(max_rounds=0, fit_evaluations=40, heldout_evaluations=40))
    cuts = [f for f in d.findings if (f.stage, f.what) == ("synthesis", "lambda")]
    assert len(cuts) == len(data)
    expected = 0.95 * 0.97 * 2400.0 / (733.3 + 589.5 + 279.6)
    for f in cuts:
        assert f"λ cut to {expected:.4g}" in f.detail, f.detail
    assert np.isfinite(d.heldout_error_after)


def test_tests_whose_masses_disagree_are_reported():
    # the same building, one test's stage-1 mass 25 % low (as a near-resonant roof DOF biases it on
    # a shear frame's record, solvers_bench/other_buildings.py): stated as a finding of stage 1
    # beyond twice Table 3.3's scatter (7.8 %), silent at the twins' 5 %
    base, data, start, _ = synthetic(None, "medium", 3)
    settings = ReleaseSettings(max_rounds=0, fit_evaluations=40, heldout_evaluations=40)
    for factor, reported in ((0.75, True), (0.95, False)):
        biased = {**start, "B": dataclasses.replace(start["B"], m=factor * start["B"].m)}
        d = diagnose_release_data(base, data[:1], data[1:], biased, settings=settings)
        masses = [f for f in d.findings if (f.stage, f.what) == ("isolation", "mass")]
        assert bool(masses) == reported
        if reported:
            assert "test B" in masses[0].detail and "33%" in masses[0].detail, masses[0].detail


def test_a_diagnosis_without_a_heldout_test_says_that_the_bic_alone_decides():
    base, data, start, _ = synthetic(None, "medium", 3)
    settings = ReleaseSettings(max_rounds=0, fit_evaluations=40, heldout_evaluations=40)
    alone = diagnose_release_data(base, data[:1], [], start, settings=settings)
    assert alone.heldout_error_after is None
    assert [f.what for f in alone.findings if f.stage == "split"] == ["no held-out test"]
    held = diagnose_release_data(base, data[:1], data[1:], start, settings=settings)
    assert not [f for f in held.findings if f.stage == "split"]


def test_an_effect_parameter_pinned_to_a_bound_of_its_range_is_a_finding():
    lib = {e.name: e for e in (*model_effects(), *sensor_effects(["3FL-X"]))}
    second, spread, branch, gain = (lib[n] for n in ("second_rubber", "distributed_rubber", "maxwell_rubber",
                                                     "gain_lag:3FL-X"))
    top = second.parameters[0].upper  # the fraction's upper bound
    fit = ModelFit((AppliedEffect(superstructure_scale(), {"scale": 0.67}),  # a base refinement: not a finding
                    AppliedEffect(second, {"fraction": top * (1 - 1e-6), "uy_ratio": 0.27}),
                    AppliedEffect(spread, {"fraction": 0.3, "uy_low": 1.0, "uy_high": 10.0}),  # low end at its null
                    AppliedEffect(branch, {"stiffness_ratio": 0.05, "tau_s": 5.0}),
                    AppliedEffect(gain, {"gain": 1.2, "lag_s": 0.0})), {}, {}, {}, 0)
    found = {f.what: f for f in bound_findings(fit)}
    assert set(found) == {"second_rubber.fraction", "distributed_rubber.uy_high", "maxwell_rubber.tau_s"}
    assert all(f.stage == "loop" for f in found.values())
    assert "upper bound of its range [0.02, 0.6]" in found["second_rubber.fraction"].detail
    # 0.1 % of the range (in logs for tau) from the bound is on it, 1 % is not
    tau = branch.parameters[1]
    inside = tau.upper * (tau.lower / tau.upper) ** 0.01
    fit = dataclasses.replace(fit, effects=(AppliedEffect(branch, {"stiffness_ratio": 0.05, "tau_s": inside}),))
    assert bound_findings(fit) == []


def test_a_reidentified_diagnosis_reports_the_first_base_and_exports_both_models(tmp_path):
    # a roof gain and lag on synthetic records: the loop once without it, and again from another
    # base model (λ 0.99: what a re-identification changes) holding the gain at the injected values.
    # The merged diagnosis keeps the first's errors before and the second's after, and its two
    # exported configs, rerun by the single-run engine (not the loop's batched path), give the
    # first's base errors and the second's final errors to 0.1 pp
    from hbis.loop.release.diagnose import reidentified
    from hbis.loop.release.export import config_errors, model_configs
    from hbis.config import load_config
    from hbis.model.sensors import SensorEffect

    base, data, start, truth = synthetic("sensor.gain_lag", "medium", 3)
    gain = next(e for e in sensor_effects(["3FL-X"]) if e.name == "gain_lag:3FL-X")
    settings = ReleaseSettings(max_rounds=0, fit_evaluations=300, heldout_evaluations=200)
    first = diagnose_release_data(base, data[:1], data[1:], start, settings=settings)
    second = diagnose_release_data(dataclasses.replace(base, lam=0.99), data[:1], data[1:], start, settings=settings,
                                   effects=(AppliedEffect(gain, dict(truth)),))
    assert second.heldout_error_after < first.heldout_error_after  # the gain explains the roof
    sensors = (SensorEffect("3FL-X", truth["gain"], truth["lag_s"]),)
    d = reidentified(first, second, sensors)
    assert (d.error_before, d.heldout_error_before, d.identified) == (first.error_before, first.heldout_error_before,
                                                                      first.identified)
    assert (d.error_after, d.heldout_error_after) == (second.error_after, second.heldout_error_after)
    assert [a.effect.name for a in d.effects] == ["gain_lag:3FL-X"]
    assert [f.what for f in d.findings].count("reidentified") == 1
    after = {**d.final.errors, **d.heldout_after}
    before = {**d.base.errors, **d.heldout_before}
    for t, texts in model_configs(d, {x.test_id: x for x in data}).items():
        for label, want in (("final", after[t]), ("base", before[t])):
            path = tmp_path / f"{t}_{label}.toml"
            path.write_text(texts[label])
            got = config_errors(load_config(path), next(x for x in data if x.test_id == t))
            assert np.mean(list(got.values())) == pytest.approx(np.mean(list(want.values())), abs=0.1), (t, label)
    kept = reidentified(second, first, sensors)  # the second pass worse: the first is kept, and says so
    assert kept.error_after == second.error_after and kept.base_model_before is None
    assert "not kept" in kept.findings[-1].detail


def test_a_record_corrected_for_its_sensor_reads_the_motion(tmp_path):
    # raw records of the three-storey frame whose roof channel reads 1 + x times the motion, a few
    # ms late: corrected for that sensor's gain and processed again, the roof channel matches the
    # generator's building (with the lag) as closely as the raw one matches it with the gain too,
    # to 0.1 pp: the processing is linear and its windows scale-free, but a floor's baseline is
    # fitted to the boundary displacements of the base's transducer, which the gain does not
    # scale (measured: 5.91 against 5.93 %); the other channels are those of the raw record. (A
    # lag's correction reads the noise between samples, which lowers its variance, (1 − f)² + f²
    # at a fraction f of a sample: tests/test_config_export.py checks it on a clean signal.)
    from buildings import BUILDINGS, TESTS, write_dataset
    from hbis.identify.datasets import corrected, isolation_data, load_processed
    from hbis.loop.release.diagnose import BaseModel
    from hbis.model.sensors import SensorEffect
    from loop_injection import declared_isolation

    truth = write_dataset(tmp_path, "three", "sensor.gain_lag", "medium", 3)
    sensor = SensorEffect("3FL-X", truth["gain"])
    superstructure, m_total, n_kn, _ = BUILDINGS["three"]
    gain = next(e for e in sensor_effects(["3FL-X"]) if e.name == "gain_lag:3FL-X")
    neutral = AppliedEffect(superstructure_scale(), {"scale": 1.0})
    for pr, row in zip(load_processed(tmp_path), TESTS):
        start = {row[0]: declared_isolation(row, m_total, n_kn)}

        def roof(d, *effects):
            return fit_model(BaseModel(superstructure, 1.0), [d], (neutral, *effects), start,
                             max_evaluations=0).errors[row[0]]

        raw, fixed = isolation_data(pr), isolation_data(corrected(pr, [sensor]))
        lag = AppliedEffect(gain, {"gain": 1.0, "lag_s": truth["lag_s"]})
        with_sensor, without = roof(raw, AppliedEffect(gain, dict(truth))), roof(fixed, lag)
        assert without["3FL-X"] == pytest.approx(with_sensor["3FL-X"], abs=0.1)
        assert roof(raw, lag)["3FL-X"] > without["3FL-X"] + 1  # the gain (5.8 %) is worth 2.3 pp
        for c in ("u_b", "v_b", "GFL-X", "1FL-X", "2FL-X"):
            assert without[c] == pytest.approx(with_sensor[c], abs=1e-9), c


def test_the_records_are_corrected_for_the_sensors_added_and_for_the_best_runner_up_sensor():
    # a roof gain judged on the superstructure its channel distorted can lose to a DOF and be added
    # after it at a fraction of its size (seed 11: 0.994 for 0.933, after dof:roof); the round-1
    # runner-up holds the size (0.931), so both are hypotheses to identify the records again from.
    # Sensors on derived channels (u_b) and candidates that did not pass the rule are not
    from types import SimpleNamespace
    from hbis.loop.core import CandidateRecord
    from hbis.loop.release.diagnose import sensor_hypotheses

    library = release_library({"GFL-X": ("acc", 0), "3FL-X": ("acc", 3), "u_b": ("disp", 0)}, 3)
    by = {e.name: e for e in library}

    def record(name, status, held, **values):
        return CandidateRecord(name, by[name].family, 1, 0.1, status, "", 1.0, held, -5.0, values)

    rounds = (record("dof:roof", "accepted", 8.6, mass_ratio=0.008, freq_hz=5.4, zeta_a=0.19),
              record("gain_lag:3FL-X", "runner-up", 11.97, gain=0.931, lag_s=0.0037),
              record("gain_lag:GFL-X", "runner-up", 12.5, gain=1.01, lag_s=0.0),
              record("gain_lag:u_b", "runner-up", 9.0, gain=1.02, lag_s=0.0),
              record("offset:3FL-X", "rejected", 7.0, offset=0.01))
    raw = {"GFL-X": None, "3FL-X": None}
    dof = AppliedEffect(by["dof:roof"], {"mass_ratio": 0.008, "freq_hz": 5.4, "zeta_a": 0.19})
    added = AppliedEffect(by["gain_lag:3FL-X"], {"gain": 0.994, "lag_s": 0.0057})
    runner = (AppliedEffect(by["gain_lag:3FL-X"], {"gain": 0.931, "lag_s": 0.0037}),)
    got = sensor_hypotheses(SimpleNamespace(effects=(dof,), candidates=rounds), library, raw)
    assert got == [runner]
    got = sensor_hypotheses(SimpleNamespace(effects=(dof, added), candidates=rounds), library, raw)
    assert got == [(added,), runner]
    assert sensor_hypotheses(SimpleNamespace(effects=(dof,), candidates=rounds[:1] + rounds[3:]), library, raw) == []


def test_a_diagnosis_that_finds_a_sensor_identifies_the_corrected_records_again(tmp_path, monkeypatch):
    # the command's path with the stages and the loop replaced by stand-ins: a first diagnosis that
    # accepts a roof gain makes the records be identified again with that channel divided by the
    # gain (the others untouched) and the loop run from that base with the gain held; a second
    # identification that stops leaves the first diagnosis, with what stopped it as a finding
    import hbis.loop.release.diagnose as dg
    from buildings import write_dataset
    from hbis.errors import ModelError

    write_dataset(tmp_path, "three", None, "medium", 3)
    base, data, start, _ = synthetic(None, "medium", 3)
    gain = next(e for e in sensor_effects(["3FL-X"]) if e.name == "gain_lag:3FL-X")
    cheap = ReleaseSettings(max_rounds=0, fit_evaluations=20, heldout_evaluations=20)
    first = diagnose_release_data(base, data[:1], data[1:], start, settings=cheap)
    found = dataclasses.replace(first, final=dataclasses.replace(
        first.final, effects=first.final.effects + (AppliedEffect(gain, {"gain": 1.25, "lag_s": 0.0}),)))
    seen, held = [], []

    def identify(records, **kw):
        seen.append({r.test_id: r.record.data for r in records})
        if len(seen) == 2 and stop:
            raise ModelError("stage 2 stopped")
        return base, {r.test_id: start[r.test_id] for r in records}, ()

    def loop(*args, effects=(), **kw):
        held.append(effects)
        return found if not effects else dataclasses.replace(first, heldout_error_after=first.heldout_error_after - 1)

    monkeypatch.setattr(dg, "identify_base", identify)
    monkeypatch.setattr(dg, "diagnose_release_data", loop)
    for stop in (False, True):
        seen.clear()
        held.clear()
        d = dg.diagnose_release(tmp_path, progress=False)
        assert len(seen) == 2
        for t, raw in seen[0].items():
            np.testing.assert_allclose(seen[1][t]["3FL-X"], raw["3FL-X"] / 1.25, rtol=1e-12)
            assert all(np.array_equal(seen[1][t][c], raw[c]) for c in raw if c != "3FL-X")
        why = [f.detail for f in d.findings if f.what == "reidentified"]
        if stop:
            assert len(held) == 1 and d.heldout_error_after == found.heldout_error_after
            assert len(why) == 1 and "stage 2 stopped" in why[0]
        else:
            assert [a.effect.name for a in held[1]] == ["gain_lag:3FL-X"]
            assert d.heldout_error_after == first.heldout_error_after - 1 and len(why) == 1


def test_a_heldout_start_that_makes_no_building_is_passed_over():
    # a model with a DOF on the base slab of 8 % of the building mass, and a held-out start whose
    # ratios are ten times too stiff: the mass its push force gives leaves a base slab lighter than
    # the DOF. Alone that start cannot be evaluated; beside a start that can, it is passed over
    base, data, start, _ = synthetic(None, "medium", 3)
    dof = next(e for e in model_effects() if e.name == "dof:base")
    fit = fit_model(base, data[:1], (AppliedEffect(superstructure_scale(), {"scale": 1.0}),
                                     AppliedEffect(dof, {"mass_ratio": 0.08, "freq_hz": 3.0, "zeta_a": 0.02})),
                    {data[0].test_id: start[data[0].test_id]}, max_evaluations=0)
    tid = data[1].test_id
    stiff = dataclasses.replace(start[tid], **{k: 10 * getattr(start[tid], k) for k in ("k0_m", "k1_m", "Q_m", "muN_m")})
    with pytest.raises(ModelError, match="exceeds the base mass"):
        heldout_errors(base, fit, data[1:], {tid: stiff}, max_evaluations=0)
    _, isos = heldout_errors(base, fit, data[1:], {tid: [stiff, start[tid]]}, max_evaluations=0)
    assert isos[tid].k0_m == pytest.approx(start[tid].k0_m)


@pytest.mark.slow
def test_a_stiffened_model_reruns_from_its_config_file(tmp_path):
    # a diagnosis holding a stiffening spring (given: the rounds do not run): each test's exported
    # config, rerun by the single-run engine (not the loop's batched path), gives the diagnosis' own
    # final errors to 0.1 pp, the spring written as a [[model.stiffening]] table
    from hbis.config import load_config
    from hbis.loop.release.export import config_errors, model_configs

    base, data, start, _ = synthetic("rubber.stiffening", "medium", 3)
    stiff = next(e for e in model_effects() if e.name == "stiffening_rubber")
    settings = ReleaseSettings(max_rounds=0, fit_evaluations=300, heldout_evaluations=200)
    d = diagnose_release_data(base, data[:1], data[1:], start, settings=settings,
                              effects=(AppliedEffect(stiff, {"stiffness_ratio": 0.4, "onset_m": 0.05}),))
    after = {**d.final.errors, **d.heldout_after}
    for t, texts in model_configs(d, {x.test_id: x for x in data}).items():
        assert "[[model.stiffening]]" in texts["final"]
        path = tmp_path / f"{t}.toml"
        path.write_text(texts["final"])
        got = config_errors(load_config(path), next(x for x in data if x.test_id == t))
        assert np.mean(list(got.values())) == pytest.approx(np.mean(list(after[t].values())), abs=0.1), t


def test_a_stiffening_shape_the_training_tests_do_not_fix_is_a_finding():
    # measured (docs/loop_release.md, Large-strain stiffening): the two-storey frame's injected
    # steep onset refitted at exponents 1, 2, 3 fits the training test within 0.01 pp and predicts
    # the held-out one over 1.25 pp (base held-out 7.67 %: the rule's drop max(0.2, 3 %) = 0.23 pp);
    # held-out errors within the drop (constructed: 0.09 pp apart), or training errors apart by more
    # than it, give no finding
    rule = AcceptanceRule()
    two = {1.0: (4.062, 4.443), 2.0: (4.071, 5.694), 3.0: (4.068, 5.148)}
    f = shape_finding(rule, 7.672, two)
    assert (f.stage, f.what) == ("loop", "stiffening_shape")
    assert "1, 2, 3" in f.detail and "4.06, 4.07, 4.07 %" in f.detail and "4.44, 5.69, 5.15 %" in f.detail
    assert shape_finding(rule, 6.02, {1.0: (4.9, 5.47), 2.0: (4.9, 5.44), 3.0: (4.9, 5.38)}) is None
    assert shape_finding(rule, 7.672, {**two, 3.0: (4.5, 5.097)}) is None
