"""One-stage identification of the whole building on the batched kernel (twin test 09)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import shared_path

from hbis.identify.datasets import isolation_data, load_processed, superstructure_data
from hbis.identify.full import FullFitness, full_buildings, full_names, full_space, identify_full


@pytest.fixture(scope="module")
def twin09():
    truth = json.loads(shared_path("augusta-twin", "truth.json").read_text())
    pr = load_processed(shared_path("augusta-twin"), ["09"])[0]
    return truth, isolation_data(pr), superstructure_data(pr)


def _truth_vector(truth):
    p = truth["tests"]["09"]["params"]
    ss = truth["declared_model"]["superstructure"]
    m = p["m_total"]
    floors = np.array(ss["masses_t_at_2400"][1:]) * m / 2400.0
    phi1 = np.array(ss["mode_shapes_columns"])[:, 0]
    return np.concatenate([[p["k0"] / m, p["k1"] / m, p["Q"] / m, p["mu_pct"] / 100 * p["N_kN"] / m, 0.0],
                           floors / m, 1.0 / np.array(ss["fixed_base_freq_hz"]), ss["damping_ratio"],
                           phi1[:-1] / phi1[-1]])


def test_truth_is_near_the_optimum_and_unphysical_candidates_are_walled(twin09):
    truth, iso, sup = twin09
    xt = _truth_vector(truth)
    fit = FullFitness(iso, sup)
    f_truth = fit(xt[None])[0]
    bad = xt.copy()
    bad[1] = bad[0] * 1.1  # k1 > k0
    assert full_buildings(bad[None], 3) == [None]
    f = fit(np.stack([xt, bad, xt * 1.05]))
    print("fitness at the truth:", f_truth)
    assert f[1] == 1e3 and f[2] > f_truth and f_truth < 0.1


def test_one_stage_fit_recovers_the_truth_from_a_perturbed_start(twin09):
    truth, iso, sup = twin09
    xt = _truth_vector(truth)
    start = dict(zip(full_names(3), xt * np.exp(0.05 * np.random.default_rng(1).standard_normal(xt.size))))
    start["zeta"] = 0.002
    res = identify_full(iso, sup, space=full_space(3, sigma0=0.03, start=start), runs=1, seed=1,
                        progress=False, maxfevals=2500)
    p, t = res.parameters, truth["tests"]["09"]["params"]
    print("one-stage:", {k: round(v, 5) for k, v in p.items()}, "NRMSE", res.nrmse, "eval/s", res.evaluations_per_s)
    assert res.identification.best_f <= FullFitness(iso, sup)(xt[None])[0] * 1.02
    assert p["m"] == pytest.approx(t["m_total"], rel=0.03)
    assert p["k0"] == pytest.approx(t["k0"], rel=0.05)
    assert p["k1"] == pytest.approx(t["k1"], rel=0.03)
    assert p["Q"] == pytest.approx(t["Q"], rel=0.03)
    assert json.loads(json.dumps(res.as_dict()))["m"] == pytest.approx(p["m"])
    freqs = 1.0 / np.array([p["T1"], p["T2"], p["T3"]])
    assert freqs == pytest.approx(truth["declared_model"]["superstructure"]["fixed_base_freq_hz"], rel=0.03)
