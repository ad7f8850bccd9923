"""A release-test dataset without push forces (the load cell is optional in the record format):
the diagnosis completes, says where each mass comes from, and finds the undeclared effect of the
vfriction twin as it does with the push forces (reference: truth.json, and the issue's figure of a
held-out error down by at least 40 %)."""

import json
import shutil

import pytest

from conftest import shared_path
from hbis.cli import main
from hbis.loop.release.diagnose import NOMINAL_MASS_T


def _without_push(tmp_path, drop):
    src = shared_path("augusta-twin-vfriction")
    for t in ("05", "09"):
        shutil.copy(src / f"{t}.csv.gz", tmp_path / f"{t}.csv.gz")
        meta = json.loads((src / f"{t}.json").read_text())
        if t in drop:
            del meta["push_force_kN"]
        (tmp_path / f"{t}.json").write_text(json.dumps(meta))
    return json.loads((src / "truth.json").read_text())["undeclared_effect"]


@pytest.mark.slow
@pytest.mark.parametrize("drop", [("09",), ("05", "09")], ids=["held-out test", "every test"])
def test_a_dataset_without_push_forces_is_diagnosed(drop, tmp_path, capsys):
    truth = _without_push(tmp_path, drop)
    assert main(["diagnose", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    (mass,) = [f for f in out["findings"] if f["what"] == "push_force"]
    assert ", ".join(drop) in mass["detail"]
    assert (f"{NOMINAL_MASS_T:.0f} t" in mass["detail"]) == (len(drop) == 2)
    (effect,) = out["effects"]
    assert effect["family"] == "friction.velocity"
    values = {k: p["value"] for k, p in effect["parameters"].items()}
    assert values["mu_min_ratio"] == pytest.approx(truth["mu_min"] / truth["mu_max"], rel=0.25)
    assert values["v_ref_mps"] == pytest.approx(truth["v_ref"], rel=0.25)
    assert out["heldout_error_after"] <= 0.6 * out["heldout_error_before"]


def test_the_mass_of_tests_without_a_push_force_must_be_positive(tmp_path, capsys):
    _without_push(tmp_path, ("09",))
    assert main(["diagnose", str(tmp_path), "--mass", "-5"]) != 0
    assert "--mass must be a positive number of tonnes" in capsys.readouterr().err
