"""``hbis earthquake``: JSON contents, scaling, code demand, report files, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import DATA, ROOT
from hbis.cli import main
from hbis.earthquake.code import code_displacement_demand, ntc08_spectrum
from hbis.earthquake.scaling import scale_to_code
from hbis.io.ground_motion import read_ground_motion

CONFIG = ROOT / "examples" / "augusta_test9.toml"
RECORDS = [DATA / "ground_motions" / "RSN1111_KOBE_NIS000.AT2", DATA / "ground_motions" / "elcentro_ns_chopra.csv"]
SITE = ["--ag-g", "0.289", "--F0", "2.4", "--TC-star", "0.5", "--soil", "C", "--T-is", "2.44", "--zeta-is", "0.187"]


def _run(argv):
    return main(["earthquake", *argv])


def test_json_as_recorded_and_scaled(capsys):
    assert _run([str(CONFIG), *map(str, RECORDS), "--json", "--tail", "2", *SITE]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert _run([str(CONFIG), *map(str, RECORDS), "--json", "--tail", "2", "--scale-to-code", *SITE]) == 0
    scaled = json.loads(capsys.readouterr().out)

    records = [read_ground_motion(p) for p in RECORDS]
    spectrum = ntc08_spectrum(0.289, 2.4, 0.5, "C")
    factors = scale_to_code(records, spectrum, 2.44).factors
    for out, expected_scale in ((plain, np.ones(2)), (scaled, factors)):
        assert [r["scale"] for r in out["records"]] == pytest.approx(expected_scale, rel=1e-12)
        for r, rec, s in zip(out["records"], records, expected_scale):
            assert r["pga_g"] == pytest.approx(s * rec.pga_g, rel=1e-12)
            assert len(r["peak_floor_acceleration_g"]) == 4 and len(r["peak_drift"]) == 3
            assert r["gamma_max"] == pytest.approx(r["peak_base_displacement_m"] / 0.15, rel=1e-12)
            assert r["energy_balance_error"] < 1e-4
        assert out["mean"]["peak_base_displacement_m"] == pytest.approx(
            np.mean([r["peak_base_displacement_m"] for r in out["records"]]), rel=1e-12)
        assert out["code_demand_m"] == pytest.approx(code_displacement_demand(spectrum, 2.44, 0.187), rel=1e-12)
    assert scaled["scaling"]["min_mean_to_code_ratio"] == pytest.approx(0.9, abs=1e-12)
    assert "scaling" not in plain


def test_table_and_report(tmp_path, capsys):
    out_dir = tmp_path / "report"
    assert _run([str(CONFIG), str(RECORDS[1]), "--tail", "1", "--report", str(out_dir), "--scale-to-code", *SITE]) == 0
    text = capsys.readouterr().out
    assert "mean" in text and "code demand" in text and "elcentro_ns_chopra" in text
    names = {p.name for p in out_dir.iterdir()}
    for suffix in ("accelerations", "displacements", "drifts", "hysteresis", "energy"):
        assert f"elcentro_ns_chopra_{suffix}.png" in names
    assert {"peak_demands.png", "scaled_spectra.png", "study.json"} <= names


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--scale-to-code"], "--scale-to-code needs a code spectrum"),
        (["--ag-g", "0.289"], "needs --F0 and --TC-star"),
        (["--story-heights", "4.25,3"], "story heights"),
    ],
)
def test_errors_name_the_missing_input(extra, message, capsys):
    assert _run([str(CONFIG), str(RECORDS[1]), *extra]) == 1
    assert message in capsys.readouterr().err


def test_bad_record_is_one_message(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,acc\n0,0\n0.01,nan\n")
    (tmp_path / "bad.json").write_text('{"unit": "g"}')
    assert _run([str(CONFIG), str(bad)]) == 1
    err = capsys.readouterr().err
    assert "bad.csv" in err and "non-finite" in err
