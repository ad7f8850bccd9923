"""Synthesis: full model from the two stages, mass-scale calibration (Sec 4.7.1), errors."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from hbis.engine import Release, simulate_model

from hbis.errors import ConfigError
from hbis.identify.datasets import isolation_data, load_processed, superstructure_data
from hbis.identify.fitness import isolation_fitness, nrmse
from hbis.identify.stage1 import DEFAULT_SEARCH, IsolationParameters, identify_isolation
from hbis.identify.stage2 import (
    THESIS_TABLE_3_5,
    ModalSuperstructure,
    identify_superstructure,
    modal_superstructure,
    superstructure_space,
)
from hbis.identify.synthesis import full_building, refine_isolation, synthesize
from conftest import twin09_path

N = 13_900.0


def twin():
    truth = json.loads(twin09_path("truth.json").read_text())
    return truth, load_processed(twin09_path(), ["09"])[0]


def truth_stages(truth, tid, total=1390.0):
    """The twin's true isolation (with its mass) and its superstructure at an assumed total mass."""
    p = truth["tests"][tid]["params"]
    m = p["m_total"]
    iso = IsolationParameters(p["k0"] / m, p["k1"] / m, p["Q"] / m, p["mu_pct"] / 100 * N / m, 0.0, m)
    ss = truth["declared_model"]["superstructure"]
    floors = np.array(ss["masses_t_at_2400"][1:])
    model = ModalSuperstructure(floors / floors.sum() * total, np.array(ss["fixed_base_freq_hz"]),
                                np.array(ss["damping_ratio"]), np.array(ss["mode_shapes_columns"]))
    return iso, model, floors.sum() * m / 2400 / total


def test_full_building_splits_the_mass():
    truth = json.loads(twin09_path("truth.json").read_text())
    iso, model, lam = truth_stages(truth, "09")
    b = full_building(iso, model, lam)
    assert b.total_mass == pytest.approx(2400.0)
    declared = truth["declared_model"]["superstructure"]["masses_t_at_2400"]  # sums to 2399.9 (rounded)
    np.testing.assert_allclose(b.superstructure.masses, declared[1:], rtol=1e-12)
    assert b.base_mass == pytest.approx(2400.0 - sum(declared[1:]), rel=1e-12)
    # lambda scales the floors' K and C with their masses (frequencies unchanged, Eq 4.39)
    np.testing.assert_allclose(b.superstructure.K, lam * model.superstructure.K, rtol=1e-12)
    with pytest.raises(ConfigError, match="more than the building mass"):
        full_building(iso, model, 2.0)
    with pytest.raises(ConfigError, match="needs the building mass"):
        full_building(IsolationParameters(1, 0.5, 0.01, 0.05, 0.0, None), model, 1.0)


def test_lambda_calibration_recovers_the_twin_superstructure_mass():
    # with the twin's true stages, the 1-D search must find the true floor mass: the declared
    # 1602.4 t against the 1390 t assumed by stage 2, lambda = 1.15281 (measured 1.15277)
    truth, pr = twin()
    iso, model, lam_true = truth_stages(truth, "09")
    d = isolation_data(pr)
    s = synthesize(iso, model, disp=d.disp, vel=d.vel, acc=d.acc, dt=d.dt, u0=d.u0)
    assert s.lam == pytest.approx(lam_true, rel=1e-3)
    assert s.lambda_on_bound is None
    assert s.base_mass + s.superstructure_mass == pytest.approx(2400.0)
    # the synthesized response against the records (measured: disp <= 0.6 %, vel <= 1.1 %)
    assert max(s.nrmse["disp"]) < 1.0 and max(s.nrmse["vel"]) < 2.0
    # and against a single (not batched) engine run of the same building, read by np.interp at
    # the slip onset: batch rows equal single runs to round-off
    res = simulate_model(s.building, Release(d.u0, 0.02), d.dt, (d.disp.shape[1] + 2) * d.dt + 0.02)
    t = np.arange(d.disp.shape[1]) * d.dt + Release(d.u0, 0.02).slip_delay(s.building)
    np.testing.assert_allclose(s.response.u[0], [np.interp(t, res.time, res.u[:, j]) for j in range(4)],
                               rtol=0, atol=1e-12)


def test_bad_synthesis_input():
    truth = json.loads(twin09_path("truth.json").read_text())
    iso, model, _ = truth_stages(truth, "09")
    z = np.zeros((4, 50))
    with pytest.raises(ConfigError, match="expected \\(4, n_samples\\)"):
        synthesize(iso, model, disp=np.zeros((3, 50)), vel=z, acc=z, dt=0.01, u0=0.1)
    with pytest.raises(ConfigError, match="no admissible interval"):
        synthesize(iso, model, disp=z, vel=z, acc=z, dt=0.01, u0=0.1, lam_bounds=(1.9, 2.0))


def test_synthesis_of_identified_stages_is_no_worse_than_the_stages():
    """Both stages identified on the raw twin record 09, then combined.

    Measured (stage 1 1 run, stage 2 3 runs): stage-1 Eq 3.6 error 0.0141; the synthesized
    model's per-level Eq 3.6 0.0014; velocity NRMSE per level 1.4-1.7 % against the rigid
    model's 1.4-8.5 %. On the relative floor response (stage 2's Eq 3.18) the synthesis is
    worse than stage 2's own fit (0.019 vs 0.0057): stage 2 is driven by the measured base
    acceleration, the synthesis by its own, which carries the rigid model's bias of stage 1
    (with the true isolation parameters the same calibration gives 0.0067).
    """
    truth, pr = twin()
    d1, d2 = isolation_data(pr), superstructure_data(pr)
    s1 = identify_isolation(d1.disp, d1.vel, d1.dt, d1.u0, push_force_kN=d1.push_force_kN, runs=1,
                            scheduler=None)
    table = {k: {n: v for n, v in THESIS_TABLE_3_5[k].items() if n != "m_s"} for k in ("x0", "lower", "upper")}
    s2 = identify_superstructure(d2.base_acc, d2.rel_vel, d2.rel_acc, d2.dt, superstructure_space(**table),
                                 total_mass=1390.0, runs=3, seed=1, scheduler=None)
    syn = synthesize(s1.parameters, s2.model, disp=d1.disp, vel=d1.vel, acc=d1.acc, dt=d1.dt, u0=d1.u0)
    r = syn.response
    # stage 1's own measure (Eq 3.6 over all levels), the synthesized model with its own floors
    f_syn = float(isolation_fitness(d1.disp, d1.vel, r.u[0], r.v[0]))
    assert f_syn <= s1.identification.best_f
    assert np.all(np.array(syn.nrmse["vel"]) <= np.array(s1.nrmse_vel) + 0.05)
    # the calibrated floor mass against the twin's declared 1602.4 t (rigid-model bias of m, k:
    # measured 1616.7 t, +0.9 %)
    assert syn.superstructure_mass == pytest.approx(1602.4, rel=0.02)
    # stage 2's measure: within 4x of stage 2's own fit (measured 3.4x, see the docstring)
    assert syn.fitness <= 4 * s2.identification.best_f
    assert max(syn.nrmse_window["rel_vel"]) == pytest.approx(
        max(nrmse(d1.vel[1:, :2001] - d1.vel[0, :2001], (r.v[0, 1:] - r.v[0, :1])[:, :2001])), rel=1e-9)
    # refined: stage 1 again on the flexible model with the identified superstructure at λ
    # (measured: m -0.22 %, k0 -0.51 %, k1 -0.10 %, Q -0.46 % of truth.json; Eq 3.18 0.0182 -> 0.0090,
    # 1.6x stage 2's own 0.0057; velocity NRMSE 0.3-1.0 % per level)
    ref = refine_isolation(s1.parameters, s2.model, syn.lam, disp=d1.disp, vel=d1.vel, dt=d1.dt, u0=d1.u0,
                           push_force_kN=d1.push_force_kN)
    got, p = ref.parameters.physical(), truth["tests"]["09"]["params"]
    for name, key in (("m", "m_total"), ("k0", "k0"), ("k1", "k1"), ("Q", "Q")):
        assert got[name] == pytest.approx(p[key], rel=0.01), name
    syn2 = synthesize(ref.parameters, s2.model, disp=d1.disp, vel=d1.vel, acc=d1.acc, dt=d1.dt, u0=d1.u0)
    assert syn2.fitness <= 0.6 * syn.fitness and syn2.fitness <= 2 * s2.identification.best_f
    assert np.all(np.array(syn2.nrmse["vel"]) <= np.array(syn.nrmse["vel"]))
    assert syn2.superstructure_mass == pytest.approx(1602.4, rel=0.01)


def test_refinement_starts_outside_the_physical_bounds():
    """Stage 1 searches ratios, so a rigid result can lie outside the physical default bounds at its
    mass (the breakaway twin's test 10: k0 = 1249 kN/m below 1500); the refinement then moves that
    bound instead of refusing the start. Twin test 09 from k0 = 1400 kN/m: the same optimum as from
    the rigid result (measured: equal fitness to 1e-16, k0 2106 kN/m), within 1 % of truth.json."""
    truth, pr = twin()
    d1 = isolation_data(pr)
    s1 = identify_isolation(d1.disp, d1.vel, d1.dt, d1.u0, push_force_kN=d1.push_force_kN, runs=1, scheduler=None)
    low = dataclasses.replace(s1.parameters, k0_m=s1.parameters.k0_m * 1400.0 / s1.parameters.physical()["k0"])
    assert low.physical()["k0"] < DEFAULT_SEARCH["lower"]["k0"]
    ss = modal_superstructure([733.3, 589.5, 279.6], 1 / np.array([4.1, 12.8, 19.9]), [0.0352, 0.0697, 0.028],
                              [0.452, 0.812, 1.0])
    kw = dict(disp=d1.disp, vel=d1.vel, dt=d1.dt, u0=d1.u0, push_force_kN=d1.push_force_kN)
    from_low, from_rigid = refine_isolation(low, ss, 1.0, **kw), refine_isolation(s1.parameters, ss, 1.0, **kw)
    assert from_low.identification.best_f == pytest.approx(from_rigid.identification.best_f, rel=1e-6)
    assert from_low.parameters.physical()["k0"] == pytest.approx(truth["tests"]["09"]["params"]["k0"], rel=0.01)
