"""``hbis identify``: its JSON, reports, and clear errors for bad input."""

from __future__ import annotations

import gzip
import json
import shutil

import numpy as np
import pytest

import hbis
from hbis.engine import Release
from hbis.cli import main
from hbis.identify.datasets import isolation_data, load_processed
from hbis.identify.fitness import nrmse
from conftest import shared_path, twin09_path

TABLE_3_4 = {"D_y", "k_eff", "T_0", "T_eff", "T_1", "f_0", "f_eff", "f_1", "W_D_rubber", "W_D_sliders",
             "zeta_rubber", "zeta_sliders", "zeta_eq"}


def run_cli(capsys, *argv):
    code = main(["identify", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_isolation_json_and_report(capsys, tmp_path):
    twin = twin09_path()
    truth = json.loads(twin09_path("truth.json").read_text())["tests"]["09"]["params"]
    code, out, err = run_cli(capsys, str(twin), "--test", "09", "--stage", "isolation", "--runs", "1",
                             "--scheduler", "sync", "--json", "--report", str(tmp_path))
    assert code == 0, err
    d = json.loads(out)
    assert d["test_id"] == "09" and d["stage"] == "isolation"
    p = d["parameters"]
    assert set(p) == {"m", "k0", "k1", "Q", "mu", "zeta"}
    # units of the JSON: m [t], k0, k1 [kN/m per bearing], Q [kN per bearing], mu, zeta [%]
    assert p["m"] == pytest.approx(truth["m_total"], rel=0.03)
    assert p["k1"] == pytest.approx(truth["k1"], rel=0.03)
    assert p["Q"] == pytest.approx(truth["Q"], rel=0.03)
    assert p["mu"] == pytest.approx(truth["mu_pct"], rel=0.03)
    assert d["repeat"] == "1/1" and len(d["runs"]) == 1 and d["error"] == d["runs"][0]["error"]
    assert set(d["derived"]) == TABLE_3_4
    assert d["mass_source"] == "push_force" and d["on_bound"] == {"zeta": "lower"}
    for name in ("09_isolation.json", "09_isolation.md", "09_isolation_response.png",
                 "09_isolation_hysteresis_energy.png", "09_isolation_profiles.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert json.loads((tmp_path / "09_isolation.json").read_text())["parameters"] == p


def test_superstructure_json_array_for_several_tests(capsys):
    twin = shared_path("augusta-twin")
    code, out, err = run_cli(capsys, str(twin), "--test", "09", "--test", "10", "--stage", "superstructure",
                             "--runs", "1", "--scheduler", "sync", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert [x["test_id"] for x in d] == ["09", "10"]
    for x in d:
        assert set(x["parameters"]) == {"masses", "frequencies", "damping", "modes"}
        # one run asked; when it leaves a mode switched off, a warm search of two runs with the
        # modes turned follows and its count is reported (identify_superstructure's turn_runs)
        assert len(x["parameters"]["frequencies"]) == 3 and x["repeat"] in ("1/1", "1/2", "2/2")
        assert {"K_ss", "C_ss"} <= set(x["derived"])


def test_text_output(capsys):
    code, out, _ = run_cli(capsys, str(twin09_path()), "--test", "09", "--stage", "superstructure",
                           "--runs", "1", "--scheduler", "sync")
    assert code == 0 and "test 09 — superstructure" in out and "Hz" in out


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--bounds", "k0=5000:2000"], "lower bound 5000.0 is not below upper bound 2000.0"),
        (["--start", "k1=100"], "start point 100.0 is outside"),
        (["--start", "stiffness=1"], "unknown parameter 'stiffness'"),
        (["--bounds", "k0=1:x"], "is not a number"),
        (["--bounds", "k0=5"], "expected NAME=LO:HI"),
        (["--test", "99"], "no test '99'"),
        (["--runs", "0"], "--runs must be >= 1"),
        (["--mass", "-5"], "--mass must be a positive"),
        (["--model", "flexible"], "--model flexible needs --superstructure"),
        (["--superstructure", "modes.json"], "--superstructure is used by --model flexible only"),
    ],
)
def test_bad_input_exits_1_with_one_message(capsys, extra, message):
    code, out, err = run_cli(capsys, str(twin09_path()), "--stage", "isolation", "--runs", "1",
                             "--scheduler", "sync", *extra)
    assert code == 1
    assert message in err and "Traceback" not in err
    assert err.startswith("hbis identify: error:")


def test_start_and_bounds_name_the_parameters_of_the_records_building(capsys, tmp_path):
    # a two-storey frame's raw record: T1/T2 are its names, T3 is not; started and bounded by the
    # user, the search keeps T1 inside the bounds and reaches the frame's eigenfrequencies (scipy's
    # eigenproblem, 3 %: the twin-record target of stage 2)
    from buildings import BUILDINGS, write_dataset

    write_dataset(tmp_path, "two", None, "medium", 3)
    true_hz = BUILDINGS["two"][0].frequencies_hz  # 3.32, 7.44 Hz
    code, out, err = run_cli(capsys, str(tmp_path), "--test", "A", "--stage", "superstructure", "--runs", "1",
                             "--scheduler", "sync", "--start", "T1=0.31", "--bounds", "T1=0.28:0.32", "--json")
    assert code == 0, err
    f = np.array(json.loads(out)["parameters"]["frequencies"])
    assert 1 / 0.32 <= f[0] <= 1 / 0.28
    np.testing.assert_allclose(f, true_hz, rtol=0.03)
    code, _, err = run_cli(capsys, str(tmp_path), "--test", "A", "--stage", "superstructure", "--start", "T3=0.1")
    assert code == 1 and "unknown parameter 'T3'" in err and "'T2'" in err


def test_records_without_floor_channels_and_missing_dataset(capsys, tmp_path):
    # a copy of test 09 with the base channels only: stage 2 has nothing to fit
    src = twin09_path()
    meta = json.loads((src / "09.json").read_text())
    keep = ["GFL-25X", "X1-25"]
    meta["channels"] = {k: v for k, v in meta["channels"].items() if k in keep}
    (tmp_path / "09.json").write_text(json.dumps(meta))
    with gzip.open(src / "09.csv.gz", "rt") as fh, gzip.open(tmp_path / "09.csv.gz", "wt") as out:
        header = fh.readline().rstrip("\n").split(",")
        cols = [0] + [header.index(k) for k in keep]
        out.write(",".join(header[c] for c in cols) + "\n")
        for line in fh:
            row = line.rstrip("\n").split(",")
            out.write(",".join(row[c] for c in cols) + "\n")
    code, _, err = run_cli(capsys, str(tmp_path), "--stage", "superstructure", "--runs", "1", "--scheduler", "sync")
    assert code == 1 and "needs accelerometers above the base" in err and "Traceback" not in err
    shutil.rmtree(tmp_path / "none", ignore_errors=True)
    code, _, err = run_cli(capsys, str(tmp_path / "none"), "--stage", "isolation", "--scheduler", "sync")
    assert code == 1 and "not a directory" in err


@pytest.mark.slow
def test_synthesis_json(capsys, tmp_path):
    code, out, err = run_cli(capsys, str(twin09_path()), "--test", "09", "--stage", "synthesis",
                             "--runs", "1", "--scheduler", "sync", "--json", "--report", str(tmp_path / "new" / "report"))
    assert code == 0, err
    tmp_path = tmp_path / "new" / "report"  # a folder that did not exist: the command makes it
    d = json.loads(out)
    assert {"isolation", "superstructure", "lambda", "base_mass"} <= set(d["parameters"])
    assert d["parameters"]["base_mass"] + d["parameters"]["superstructure_mass"] == pytest.approx(
        d["parameters"]["isolation"]["m"])
    assert len(d["nrmse"]["acc"]) == 4 and len(d["nrmse"]["rel_vel"]) == 3
    assert set(d["repeat"]) == {"isolation", "superstructure"}
    assert (tmp_path / "09_synthesis_response.png").exists()
    assert (tmp_path / "09_superstructure_modes_energy.png").exists()
    assert 'href="09_model.toml"' in (tmp_path / "index.html").read_text()  # written before the page
    # the synthesized model as a config: rerun, it reproduces the synthesis' errors against the
    # record (sampled from its own slip onset, as the synthesis does)
    cfg = hbis.load_config(tmp_path / "09_model.toml")
    assert cfg.building.base_mass == pytest.approx(d["parameters"]["base_mass"], rel=1e-12)
    assert cfg.building.superstructure.masses.tolist() == pytest.approx(d["parameters"]["floor_masses"], rel=1e-12)
    res = hbis.simulate(cfg)
    data = isolation_data(load_processed(twin09_path(), ["09"])[0])
    p = d["parameters"]["isolation"]
    m = p["m"]
    delay = Release(data.u0, 0.02).slip_delay(cfg.building)
    t = np.arange(data.disp.shape[1]) * data.dt + delay
    u = np.interp(t, res.time, res.u[:, 0])
    assert float(nrmse(data.disp[:1], u[None])[0]) == pytest.approx(d["nrmse"]["disp"][0], rel=1e-6)
