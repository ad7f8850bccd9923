"""One-stage identification of the whole building on the batched kernel (twin test 09)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import twin09_path

from hbis.cli import main
from hbis.identify.datasets import isolation_data, load_processed, superstructure_data
from hbis.identify.full import (WARM_START_RUNS, FullFitness, full_buildings, full_names, full_space, identify_full,
                                log_channel_errors)


@pytest.fixture(scope="module")
def twin09():
    truth = json.loads(twin09_path("truth.json").read_text())
    pr = load_processed(twin09_path(), ["09"])[0]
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


def _assert_recovers_truth(p, truth):
    """Stage 1's tolerances on the isolation, stage 2's on the frequencies."""
    t = truth["tests"]["09"]["params"]
    assert p["m"] == pytest.approx(t["m_total"], rel=0.03)
    assert p["k0"] == pytest.approx(t["k0"], rel=0.05)
    assert p["k1"] == pytest.approx(t["k1"], rel=0.03)
    assert p["Q"] == pytest.approx(t["Q"], rel=0.03)
    assert p["mu"] == pytest.approx(t["mu_pct"] / 100, rel=0.03)
    freqs = 1.0 / np.array([p["T1"], p["T2"], p["T3"]])
    assert freqs == pytest.approx(truth["declared_model"]["superstructure"]["fixed_base_freq_hz"], rel=0.03)


def test_log_channel_errors_by_hand():
    measured = np.array([[1.0, 2.0], [0.0, 3.0]])
    model = np.array([[[1.5, 2.0], [0.0, 2.0]], [[1.0, 1.0], [1.0, 3.0]]])
    # channel energies 5 and 9; squared errors (0.25, 1) and (1, 1)
    expected = [np.log(0.25 / 5) + np.log(1 / 9), np.log(1 / 5) + np.log(1 / 9)]
    assert log_channel_errors(measured, model) == pytest.approx(expected, rel=1e-14)


def test_warm_start_steps_are_relative_to_the_start():
    start = {"k0/m": 0.88, "T1": 0.244, "T3": 0.0503, "zeta1": 0.035, "phi1": 0.45}
    space = full_space(3, start=start, step=0.02)
    x = np.array(space.x0)
    # one initial standard deviation in physical units: 2 % of each start value
    for name, value in start.items():
        i = space.index(name)
        z = space.to_unit(x)
        z[i] += np.broadcast_to(space.sigma0, (space.n,))[i]
        assert space.from_unit(z)[i] - value == pytest.approx(0.02 * value, rel=0.01), name
        assert x[i] == value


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
    # the truth explains all but 1e-3 of every channel's energy on average (14 channels)
    assert f[1] == 1e3 and f[2] > f_truth and f_truth < 14 * np.log(1e-3)


def test_one_stage_fit_recovers_the_truth_from_a_start_outside_the_tolerances(twin09):
    """Every parameter starts 10-20 % off the truth (random sign and size), well outside the
    3-5 % tolerances checked, and the search (step 15 % of each start value, 3 IPOP runs of
    6,000 evaluations) must end inside them and below the truth's fitness.

    Measured: run 2 of 3 reaches it (f -122.99 against -121.07 at the truth): m -0.16 %,
    k0 -0.31 %, k1 -0.01 %, Q -0.35 %, mu -0.62 %. With the record's onset on a sample the truth
    scored -120.98 and 4,000 evaluations reached -121.51; with the onset between two samples
    (docs/signal.md §3.1) the truth fits better and 4,000 evaluations stop at -120.97, still
    descending. Not every start
    that far off gets there: from T1 +12 %, T2 -10 %, T3 +10 % (isolation 12-20 % off) the
    isolation is recovered but all three runs leave mode 3 in another minimum (f3 +54 %), the
    trap that makes stage 2 use restarts; so ``--stage full`` starts from the two-stage result
    (the CLI test below)."""
    truth, iso, sup = twin09
    xt = _truth_vector(truth)
    rng = np.random.default_rng(1)
    offset = np.exp(rng.choice([-1, 1], xt.size) * rng.uniform(0.1, 0.2, xt.size))
    offset[4] = 1.0  # the bearings' zeta is 0 in the twin: it starts at 0.002 below
    start = dict(zip(full_names(3), xt * offset))
    start["zeta"] = 0.002
    assert np.all(np.abs(np.log(np.delete(offset, 4))) >= 0.1)  # >= 10.5 % off, isolation ratios and periods too
    res = identify_full(iso, sup, space=full_space(3, start=start, step=0.15), runs=3, seed=1,
                        progress=False, maxfevals=6000)
    p = res.parameters
    print("one-stage:", {k: round(v, 5) for k, v in p.items()}, "NRMSE", res.nrmse, "eval/s", res.evaluations_per_s)
    assert res.identification.best_f <= FullFitness(iso, sup)(xt[None])[0]
    _assert_recovers_truth(p, truth)
    assert json.loads(json.dumps(res.as_dict()))["m"] == pytest.approx(p["m"])


@pytest.mark.slow
def test_cli_full_stage_from_its_default_start_recovers_the_truth(capsys, twin09):
    """``hbis identify --stage full`` as a user runs it: the two-stage warm start, then the joint fit."""
    truth, iso, sup = twin09
    code = main(["identify", str(twin09_path()), "--test", "09", "--stage", "full", "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    d = json.loads(out)
    p = d["parameters"]
    print("one-stage:", {k: round(v, 5) for k, v in p.items()}, d["evaluations"], "evaluations at",
          d["evaluations_per_s"], "/s")
    _assert_recovers_truth(p, truth)
    assert d["repeat"] == "1/1"
    two = d["two_stage"]
    assert len(two["runs"]["isolation"]) == WARM_START_RUNS["isolation"]
    assert len(two["runs"]["superstructure"]) == WARM_START_RUNS["superstructure"]
    # the joint fit ends below its own start (the two-stage model) and below the truth
    fit = FullFitness(iso, sup)
    iso_2, ss_2 = two["parameters"]["isolation"], two["parameters"]["superstructure"]
    m = iso_2["m"]
    phi1 = np.array(ss_2["modes"])[0]
    x_two = np.concatenate([[iso_2["k0"] / m, iso_2["k1"] / m, iso_2["Q"] / m, iso_2["mu"] / 100 * 13_900 / m,
                             iso_2["zeta"] / 100], np.array(two["parameters"]["floor_masses"]) / m,
                            1 / np.array(ss_2["frequencies"]), np.array(ss_2["damping"]) / 100, phi1[:-1] / phi1[-1]])
    f_two, f_truth = fit(np.stack([x_two, _truth_vector(truth)]))
    assert d["error"] == pytest.approx(fit(np.array([p[n] for n in full_names(3)])[None])[0], abs=1e-9)
    assert d["error"] < f_two and d["error"] <= f_truth
