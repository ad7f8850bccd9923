"""Ground-motion loader: real PEER files (both layouts), the CSV + sidecar form, rejections."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import DATA
from hbis.errors import RecordError
from hbis.io.ground_motion import GroundMotionRecord, read_ground_motion
from hbis.io.units import G

GM = DATA / "ground_motions"

# PGA (g) stated in the shared READMEs, computed there independently of this loader (4 decimals).
README_PGA = {
    "RSN6_IMPVALL.I_I-ELC180-hor1.AT2": (5372, 0.01, 0.2808),
    "elcentro_legacy.AT2": (4000, 0.01, 0.3129),
    "RSN292_ITALY_A-STU_313.AT2": (16392, 0.0024, 0.3053),
    "RSN125_FRIULI_A-TMZ000.AT2": (7269, 0.005, 0.3513),
    "elcentro_ns_chopra.csv": (1560, 0.02, 0.31882),
}


@pytest.mark.parametrize("filename", sorted(README_PGA))
def test_real_records_match_their_readme(filename):
    npts, dt, pga_g = README_PGA[filename]
    record = read_ground_motion(GM / filename)
    assert record.npts == npts
    assert record.dt == pytest.approx(dt, rel=1e-12)
    decimals = len(str(pga_g).split(".")[1])
    assert record.pga_g == pytest.approx(pga_g, abs=0.5 * 10.0**-decimals)


def test_ngaw2_values_first_and_last_samples():
    """First and last samples of the untouched NGA-West2 file (CRLF, padded last line), by eye."""
    record = read_ground_motion(GM / "RSN6_IMPVALL.I_I-ELC180-hor1.AT2")
    assert record.acc[0] == pytest.approx(0.9984852e-03 * G, rel=1e-15)
    assert record.acc[-1] == pytest.approx(-0.1790158e-03 * G, rel=1e-15)
    assert record.metadata["format"] == "PEER NGA AT2"
    assert "El Centro Array #9" in record.metadata["event"]


def test_legacy_layout_is_recognised():
    record = read_ground_motion(GM / "elcentro_legacy.AT2")
    assert record.metadata["format"] == "PEER AT2 (legacy header)"
    assert record.acc[0] == pytest.approx(-0.6403182e-02 * G, rel=1e-15)


def test_csv_sidecar_unit_and_time():
    record = read_ground_motion(GM / "elcentro_ns_chopra.csv")
    assert record.name == "elcentro_ns_chopra"
    assert record.acc[0] == 0.0 and record.acc[1] == pytest.approx(0.0063 * G, rel=1e-15)
    assert record.time[-1] == pytest.approx(31.18, abs=1e-12)


def test_record_is_immutable_and_scaling_keeps_source():
    record = read_ground_motion(GM / "elcentro_legacy.AT2")
    with pytest.raises(ValueError):
        record.acc[0] = 1.0
    scaled = record.scaled(2.0)
    np.testing.assert_array_equal(scaled.acc, 2.0 * record.acc)
    assert scaled.metadata["scale"] == 2.0 and scaled.source == record.source


# --- rejections -------------------------------------------------------------------

AT2_HEADER = (
    "PEER NGA STRONG MOTION DATABASE RECORD\r\n"
    "Test event, 1/1/2000, Station, 000\r\n"
    "ACCELERATION TIME SERIES IN UNITS OF {unit}\r\n"
    "NPTS=  {npts}, DT=   {dt} SEC,\r\n"
)


def _at2(tmp_path, values="  .1E-01  .2E-01  .3E-01\r\n  .4E-01,  \r\n", unit="G", npts=4, dt=".0100"):
    path = tmp_path / "rec.AT2"
    path.write_text(AT2_HEADER.format(unit=unit, npts=npts, dt=dt) + values, newline="")
    return path


def test_synthetic_at2_trailing_comma_and_crlf(tmp_path):
    record = read_ground_motion(_at2(tmp_path))
    np.testing.assert_allclose(record.acc, np.array([0.01, 0.02, 0.03, 0.04]) * G, rtol=1e-15)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"values": "  .1E-01  NaN  .3E-01  .4E-01\r\n"}, "non-finite"),
        ({"values": "  .1E-01  inf  .3E-01  .4E-01\r\n"}, "non-finite"),
        ({"npts": 5}, "NPTS=5"),
        ({"dt": "0.0000"}, "wrong time step"),
        ({"dt": "-.01"}, "wrong time step"),
        ({"unit": "FURLONGS/S/S"}, "unknown unit"),
        ({"values": "  .1E-01  x.2  .3E-01  .4E-01\r\n"}, "not a number"),
    ],
)
def test_at2_rejections_name_file_and_problem(tmp_path, kwargs, message):
    path = _at2(tmp_path, **kwargs)
    with pytest.raises(RecordError) as info:
        read_ground_motion(path)
    assert str(path) in str(info.value) and message in str(info.value)


def test_at2_velocity_file_is_rejected(tmp_path):
    path = tmp_path / "vel.AT2"
    path.write_text(AT2_HEADER.replace("ACCELERATION", "VELOCITY").format(unit="CM/S", npts=1, dt=".01") + "1.0\n")
    with pytest.raises(RecordError, match="not describe an acceleration"):
        read_ground_motion(path)


def _csv(tmp_path, rows, sidecar):
    path = tmp_path / "rec.csv"
    path.write_text("time,acc\n" + "".join(f"{t},{a}\n" for t, a in rows))
    (tmp_path / "rec.json").write_text(json.dumps(sidecar))
    return path


GOOD_ROWS = [(0.0, 0.0), (0.01, 1.0), (0.02, -2.0), (0.03, 0.5)]


def test_csv_units_convert(tmp_path):
    record = read_ground_motion(_csv(tmp_path, GOOD_ROWS, {"channels": {"acc": {"unit": "cm/s2"}}, "dt_s": 0.01}))
    np.testing.assert_allclose(record.acc, [0.0, 0.01, -0.02, 0.005], rtol=1e-15)
    assert record.dt == pytest.approx(0.01, rel=1e-12)


@pytest.mark.parametrize(
    "rows, sidecar, message",
    [
        (GOOD_ROWS[:2] + [(0.02, "nan")] + GOOD_ROWS[3:], {"unit": "g"}, "non-finite acc"),
        ([(0.0, 0), (0.01, 1), (0.025, 2), (0.03, 3)], {"unit": "g"}, "non-uniform time step"),
        (GOOD_ROWS, {"unit": "g", "dt_s": 0.02}, "wrong time step"),
        (GOOD_ROWS, {"unit": "g", "npts": 5}, "NPTS mismatch"),
        (GOOD_ROWS, {"unit": "gal"}, "unknown unit 'gal'"),
        (GOOD_ROWS, {"unit": "m"}, "not an acceleration unit"),
        (GOOD_ROWS, {"unit": "g", "channels": {"acc": {"unit": "m/s2"}}}, "disagrees"),
        (GOOD_ROWS, {"notes": "no unit"}, "no unit given"),
    ],
)
def test_csv_rejections_name_file_and_problem(tmp_path, rows, sidecar, message):
    path = _csv(tmp_path, rows, sidecar)
    with pytest.raises(RecordError) as info:
        read_ground_motion(path)
    assert "rec." in str(info.value) and message in str(info.value)


def test_csv_without_sidecar_is_rejected(tmp_path):
    path = tmp_path / "lonely.csv"
    path.write_text("time,acc\n0,0\n0.01,1\n")
    with pytest.raises(RecordError, match="sidecar lonely.json not found"):
        read_ground_motion(path)


def test_unknown_extension_and_direct_construction_checks(tmp_path):
    with pytest.raises(RecordError, match="unknown ground-motion file type"):
        read_ground_motion(tmp_path / "rec.txt")
    with pytest.raises(RecordError, match="non-finite"):
        GroundMotionRecord("x", 0.01, np.array([0.0, np.nan, 1.0]))
    with pytest.raises(RecordError, match="time step"):
        GroundMotionRecord("x", 0.0, np.zeros(3))
