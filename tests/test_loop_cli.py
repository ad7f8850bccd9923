"""``hbis diagnose`` on a small synthetic device-test dataset written in the record format."""

import gzip
import json

import numpy as np
import pytest

from hbis.cli import main
from hbis.loop.core import FAMILIES
from hbis.loop.device_models import DeviceInput, device_force

DT = 1 / 256
TRUTH = {"F_pos_kN": 3.0, "F_neg_kN": 4.0, "gap_m": 0.002}


def _write(folder, test_id, u, F, extra=None):
    t = np.arange(u.size) * DT
    cols = {"time": t, "disp": u, "force": F, **(extra or {})}
    with gzip.open(folder / f"{test_id}.csv.gz", "wt") as fh:
        fh.write(",".join(cols) + "\n")
        for row in zip(*cols.values()):
            fh.write(",".join(repr(float(v)) for v in row) + "\n")
    channels = {"disp": {"quantity": "displacement", "unit": "m"}, "force": {"quantity": "force", "unit": "kN"}}
    channels.update({n: {"quantity": "force", "unit": "kN"} for n in extra or {}})
    (folder / f"{test_id}.json").write_text(json.dumps(
        {"test_id": test_id, "kind": "device", "sampling_rate_hz": 1 / DT, "channels": channels}))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    folder = tmp_path_factory.mktemp("device")
    rng = np.random.default_rng(0)
    t = np.arange(0, 10, DT)
    strokes = {
        "sine_a": (0.02 * np.minimum(1, t / 3) + 0.002) * np.sin(2 * np.pi * 0.5 * t),
        "sine_b": 0.01 * np.sin(2 * np.pi * 1.0 * t) * np.minimum(1, t / 2),
    }
    f = np.fft.rfftfreq(t.size, DT)
    spec = (rng.normal(size=f.size) + 1j * rng.normal(size=f.size)) * ((f > 0.2) & (f < 2))
    u = np.fft.irfft(spec, t.size)
    strokes["random"] = 0.012 * u / np.abs(u).max()
    for name, u in strokes.items():
        F = device_force(TRUTH, DeviceInput(u, DT))[0]
        F = F + 0.03 * np.sqrt(np.mean(F**2)) * rng.normal(size=F.size)
        _write(folder, name, u, F, {"tension": F + 0.1 * rng.normal(size=F.size)})
    return folder


def test_diagnose_json_finds_the_backlash_and_reports_every_key(dataset, tmp_path, capsys):
    code = main(["diagnose", str(dataset), "--json", "--max-evaluations", "500", "--measured-inputs",
                 "--report", str(tmp_path / "rep")])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["validate"] == ["random"]  # the least periodic stroke is the default validation test
    assert [e["name"] for e in out["effects"]] == ["backlash"]
    gap = out["effects"][0]["parameters"]["gap_m"]
    assert gap["unit"] == "m" and gap["value"] == pytest.approx(0.002, rel=0.05)
    for key in ("error_before", "error_after", "heldout_error_before", "heldout_error_after"):
        assert isinstance(out[key], float)
    assert out["heldout_error_after"] < 3.5 < out["heldout_error_before"]  # noise is 3 %
    assert {c["name"] for c in out["candidates"]} >= {"viscous", "backlash", "bouc_wen", "lugre"}
    assert all({"score", "decision", "status"} <= set(c) for c in out["candidates"])
    # every effect and candidate names its family of the shared vocabulary beside its physics
    for item in out["effects"] + out["candidates"] + [out["base"]]:
        assert item["family"] in FAMILIES, item["name"]
        assert item["description"] and isinstance(item["parameters"], dict)
    assert out["effects"][0]["family"] == "friction.backlash"
    assert gap["null"] == 0.0 and gap["lower"] == 0.0
    # a probe score is never negative; one that would be is an optimiser failure, not ranked
    assert all(c["score"] is None or c["score"] >= 0 or c["status"] == "optimiser failure"
               for c in out["candidates"])
    assert [b["model"] for b in out["baselines"]] == ["coulomb", "coulomb+viscous", "coulomb+bouc_wen",
                                                      "coulomb+lugre", "coulomb+dahl"]
    assert all(isinstance(b["cv_error"], float) and b["heldout_error"] > 0 for b in out["baselines"])
    assert out["beats_every_baseline"] == {"random": True}
    assert out["cv_error_after"] < out["cv_error_before"]
    assert set(out["cv_errors"]) == {"sine_a", "sine_b"}
    # the final model is the truth, so its residual is the injected white noise: the pointer's
    # noise floor (second differences of the measured force) must match it, and say so
    for rec in out["unexplained"]["records"]:
        assert 0.8 < rec["residual_ms_kN2"] / rec["noise_floor_ms_kN2"] < 1.25, rec["name"]
    assert all("at the force-noise floor" in line for line in out["unexplained"]["text"])
    assert out["measured_input_model"]["uses_measured_inputs"] == ["tension"]
    # the base residual is the force the model lacks, and the tension channel carries it
    assert out["aux_correlation"]["base"]["tension"] > 0.5
    assert len(out["correlated_inputs"]) == 1 and "'tension'" in out["correlated_inputs"][0]
    assert (tmp_path / "rep" / "report.md").read_text().count("backlash") >= 1
    assert (tmp_path / "rep" / "diagnostic.png").stat().st_size > 0


def test_diagnose_rejects_unknown_ids_and_broken_release_datasets(dataset, tmp_path, capsys):
    assert main(["diagnose", str(dataset), "--validate", "nope"]) == 1
    assert "unknown test id" in capsys.readouterr().err
    # a release-test folder goes to the building-level loop, whose loader names what is missing
    (tmp_path / "r.json").write_text(json.dumps({"test_id": "01", "kind": "release"}))
    assert main(["diagnose", str(tmp_path)]) == 1
    assert "r.csv.gz: file not found" in capsys.readouterr().err
    # a folder of other records (a ground motion: no kind) is refused before anything is read
    other = tmp_path / "motion"
    other.mkdir()
    (other / "gm.json").write_text(json.dumps({"test_id": "gm", "dt_s": 0.01}))
    assert main(["diagnose", str(other)]) == 1
    err = capsys.readouterr().err
    assert "not a dataset hbis diagnose reads" in err and "'release'" in err and "'device'" in err
