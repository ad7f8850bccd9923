"""Record loaders: the shared datasets load, and malformed files raise RecordError."""

from __future__ import annotations

import gzip
import json
import string

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import shared_path
from hbis.errors import RecordError
from hbis.io.records import load_dataset, load_device_test, load_test
from hbis.io.units import G

SIDE = {
    "test_id": "T1",
    "kind": "release",
    "sampling_rate_hz": 100.0,
    "u0_m": 0.1,
    "u_res_m": 0.01,
    "channels": {
        "A0": {"quantity": "acceleration", "unit": "g", "level": 0},
        "X": {"quantity": "displacement", "unit": "mm", "level": 0},
    },
}
CSV = "time,A0,X\n0.00,0.0,100\n0.01,0.5,99\n0.02,-1.0,98\n"


def write_pair(tmp_path, csv_text, sidecar, name="T1", compress=True):
    csv = tmp_path / f"{name}.csv.gz" if compress else tmp_path / f"{name}.csv"
    data = csv_text.encode() if isinstance(csv_text, str) else csv_text
    csv.write_bytes(gzip.compress(data) if compress else data)
    side = tmp_path / f"{name}.json"
    side.write_text(sidecar if isinstance(sidecar, str) else json.dumps(sidecar))
    return side


def test_small_record_converts_units(tmp_path):
    rec = load_test(write_pair(tmp_path, CSV, SIDE))
    assert rec.test_id == "T1" and rec.dt == pytest.approx(0.01)
    np.testing.assert_allclose(rec.data["A0"], [0.0, 0.5 * G, -G])
    np.testing.assert_allclose(rec.data["X"], [0.1, 0.099, 0.098])
    assert rec.channels["A0"].level == 0 and rec.push_force_kN is None
    assert load_test(tmp_path / "T1.csv.gz").data["X"][0] == pytest.approx(0.1)


@pytest.mark.parametrize(
    "csv_text, side_patch, fragment",
    [
        ("", {}, "empty"),
        ("time,A0\n0,1\n0.01,2\n", {}, "missing column"),
        ("time,A0,X,Y\n0,1,2,3\n0.01,1,2,3\n", {}, "not described"),
        ("time,A0,X\n0,1,2\n0.01,nan,2\n0.02,1,2\n", {}, "non-finite"),
        ("time,A0,X\n0,1,2\n0.01,inf,2\n0.02,1,2\n", {}, "non-finite"),
        ("time,A0,X\n0,1,2\n0.01,1,2\n0.03,1,2\n0.04,1,2\n", {}, "non-uniform"),
        ("time,A0,X\n0,1,2\n0.01,1,2\n0.005,1,2\n", {}, "not increasing"),
        ("time,A0,X\n0,1,2\n0.01,abc,2\n", {}, "malformed"),
        (CSV, {"sampling_rate_hz": 200.0}, "disagrees"),
        (CSV, {"channels": {"A0": {"quantity": "acceleration", "unit": "furlong", "level": 0},
                            "X": SIDE["channels"]["X"]}}, "unknown unit"),
        (CSV, {"channels": {"A0": {"quantity": "force", "unit": "g", "level": 0},
                            "X": SIDE["channels"]["X"]}}, "does not match"),
        (CSV, {"u0_m": "ten"}, "u0_m"),
        (CSV, {"kind": "device"}, "kind"),
        (CSV, {"channels": {"A0": {"quantity": "acceleration", "unit": "g"},
                            "X": SIDE["channels"]["X"]}}, "level"),
    ],
)
def test_malformed_records_are_rejected(tmp_path, csv_text, side_patch, fragment):
    side = write_pair(tmp_path, csv_text, {**SIDE, **side_patch})
    with pytest.raises(RecordError, match=fragment) as info:
        load_test(side)
    assert "T1." in str(info.value)


def test_byte_order_marks_are_tolerated(tmp_path):
    side = write_pair(tmp_path, "\ufeff" + CSV, "\ufeff" + json.dumps(SIDE))
    assert load_test(side).data["X"][2] == pytest.approx(0.098)


def test_missing_partner_and_bad_json(tmp_path):
    (tmp_path / "lone.json").write_text(json.dumps(SIDE))
    with pytest.raises(RecordError, match="file not found"):
        load_test(tmp_path / "lone.json")
    with pytest.raises(RecordError, match="valid JSON"):
        load_test(write_pair(tmp_path, CSV, "{not json"))
    (tmp_path / "T1.csv.gz").write_bytes(b"not gzip at all")
    (tmp_path / "T1.json").write_text(json.dumps(SIDE))
    with pytest.raises(RecordError, match="cannot read"):
        load_test(tmp_path / "T1.json")


def test_twin_dataset_loads_sorted_without_truth(twin_dir):
    records = load_dataset(twin_dir)
    assert [r.test_id for r in records] == ["01", "04", "05", "06", "09", "10"]
    r09 = next(r for r in records if r.test_id == "09")
    side = json.loads((twin_dir / "09.json").read_text())
    assert r09.dt == pytest.approx(1e-3) and len(r09.time) == 100_000
    assert r09.u0_m == side["u0_m"] and r09.push_force_kN == side["push_force_kN"]
    # first sample of the CSV, converted from g
    first = gzip.open(twin_dir / "09.csv.gz", "rt").read(200).splitlines()[1].split(",")
    assert r09.data["GFL-25X"][0] == pytest.approx(float(first[1]) * G, rel=1e-12)
    assert r09.channels["3FL-X"].level == 3


def test_device_test_imperial_units():
    folder = shared_path("real", "friction_damper_brfd")
    dev = load_device_test(folder / "d2_sine_1Hz_1in_36lb.json")
    assert dev.dt == pytest.approx(1 / 1024)
    assert dev.force_channel == "friction_force" and dev.stroke_channel == "disp"
    # README: stroke range -1.008 ... 1.009 in, force -5.19 ... 3.70 kip
    assert dev.stroke_m.max() == pytest.approx(1.009 * 0.0254, abs=0.001 * 0.0254)
    assert dev.force_kN.min() == pytest.approx(-5.19 * 4.4482216, abs=0.01 * 4.45)
    first = gzip.open(folder / "d2_sine_1Hz_1in_36lb.csv.gz", "rt").read(400).splitlines()[1]
    lb = float(first.split(",")[4])  # actuator_force_1 in lb
    assert dev.data["actuator_force_1"][0] == pytest.approx(lb * 4.4482216152605e-3, rel=1e-12)
    with pytest.raises(RecordError, match="kind"):
        load_test(folder / "d2_sine_1Hz_1in_36lb.json")


# --- fuzzing: every malformed input loads or raises RecordError -------------------------

cell = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-5, 5).map(str),
    st.text(alphabet=string.printable, max_size=4),
)
names = st.sampled_from(["time", "A0", "X", "B", ""])


@st.composite
def csv_texts(draw):
    header = draw(st.lists(names, min_size=0, max_size=4))
    if draw(st.booleans()):
        header = ["time", "A0", "X"]
    rows = draw(st.lists(st.lists(cell, min_size=0, max_size=4), max_size=5))
    if draw(st.booleans()):
        rows = [[f"{0.01 * i:.2f}", draw(cell), draw(cell)] for i in range(draw(st.integers(0, 5)))]
    return "\n".join([",".join(header)] + [",".join(r) for r in rows])


json_values = st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3),
    max_leaves=8,
)


@st.composite
def sidecars(draw):
    side = json.loads(json.dumps(SIDE))
    for _ in range(draw(st.integers(0, 3))):
        key = draw(st.sampled_from(["test_id", "kind", "sampling_rate_hz", "u0_m", "u_res_m",
                                    "push_force_kN", "channels", "npts", "dt_s"]))
        if draw(st.booleans()):
            side.pop(key, None)
        else:
            side[key] = draw(json_values)
    if draw(st.booleans()) and isinstance(side.get("channels"), dict) and side["channels"]:
        name = draw(st.sampled_from(sorted(side["channels"])))
        field = draw(st.sampled_from(["unit", "quantity", "level"]))
        spec = side["channels"][name]
        if isinstance(spec, dict):
            side["channels"][name] = {**spec, field: draw(json_values)}
    if draw(st.integers(0, 9)) == 7:  # garbage instead of JSON, now and then
        return draw(st.text(max_size=20))
    return json.dumps(side, allow_nan=True)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(csv_text=csv_texts(), sidecar=sidecars(), raw_bytes=st.binary(max_size=30), mode=st.integers(0, 9))
def test_fuzzed_records_load_or_raise_record_error(tmp_path, csv_text, sidecar, raw_bytes, mode):
    payload = raw_bytes if mode == 7 else csv_text  # 7: not gzip / not text at all
    side = write_pair(tmp_path, payload, sidecar, compress=mode != 8)
    if mode == 8:  # only an uncompressed .csv beside the sidecar
        (tmp_path / "T1.csv.gz").unlink(missing_ok=True)
    try:
        rec = load_test(side)
    except RecordError as exc:
        assert str(exc)
    else:
        assert len(rec.time) >= 2 and all(np.isfinite(v).all() for v in rec.data.values())


def test_value_that_overflows_in_si_is_rejected(tmp_path):
    # found by the fuzzer: 1.8e307 g is finite as written but infinite in m/s²
    side = write_pair(tmp_path, "time,A0,X\n0.00,1.833136835578221e+307,0.0\n0.01,0.0,0.0",
                      '{"test_id": "T1", "kind": "release", "sampling_rate_hz": 100.0, "u0_m": 0.1, "u_res_m": 0.01, '
                      '"channels": {"A0": {"quantity": "acceleration", "unit": "g", "level": 0}, '
                      '"X": {"quantity": "displacement", "unit": "mm", "level": 0}}}')
    with pytest.raises(RecordError, match="'A0': sample 0 overflows"):
        load_test(side)
