"""``hbis process``: JSON keys and values, plots, npz, and clean errors (exit code 1)."""

from __future__ import annotations

import gzip
import json

import numpy as np
import pytest

import hbis.cli as cli
from conftest import shared_path, twin09_path


@pytest.fixture
def main(monkeypatch):
    """hbis.cli.main with only this command registered (others may not be built yet)."""
    monkeypatch.setattr(cli, "COMMANDS", ("process",))
    return cli.main


def test_json_plot_and_npz(main, tmp_path, capsys):
    rec = shared_path("augusta-twin", "01.json")
    code = main(["process", str(rec), "--json", "--plot", str(tmp_path / "fig"),
                 "--out", str(tmp_path / "p.npz")])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert [o["test_id"] for o in out] == ["01"]
    obj = out[0]
    for key in ("test_id", "t1", "t2", "td", "u0", "u_res", "e2", "peaks"):
        assert key in obj
    side = json.loads(rec.read_text())
    assert obj["u0"] == side["u0_m"] and obj["u_res"] == side["u_res_m"]
    assert obj["e2"] <= 0.02 and set(obj["td"]) == set(side["channels"]) - {"X1-25"}
    truth = json.loads((rec.parent / "truth.json").read_text())["tests"]["01"]["true_response"]
    assert obj["peaks"]["GFL-25X"]["vel_mps"] == pytest.approx(truth["peak_base_velocity_mps"], rel=0.01)
    assert {"acc_g", "vel_mps", "disp_m", "rel_acc_g", "drift"} <= set(obj["peaks"]["3FL-X"])
    # the isolation frequency: one damped cycle of the base, 1/T_1D (second reversal of the truth)
    f_iso = 1 / truth["base_reversal_times_after_release_s"][1]
    assert min(obj["spectral_peaks_hz"]["GFL-25X"], key=lambda f: abs(f - f_iso)) == pytest.approx(
        f_iso, abs=1.0 / obj["td"]["3FL-X"])  # within one frequency bin of the window
    pngs = sorted(p.name for p in (tmp_path / "fig").glob("*.png"))
    assert pngs == ["01_acceleration.png", "01_csa.png", "01_displacement.png",
                    "01_relative.png", "01_velocity.png"]
    arrays = np.load(tmp_path / "p.npz")
    assert arrays["01/disp"].shape == arrays["01/vel"].shape and arrays["01/disp"][0, 0] == side["u0_m"]


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["process", "/no/such/record.json"], "no such file"),
        (["process", "{bad}"], "channels"),
        (["process", "{rec}", "--story-heights", "4,x"], "--story-heights"),
        (["process", "{rec}", "--story-heights", "4,3"], "story heights"),
    ],
)
def test_bad_input_gives_one_message_and_exit_1(main, tmp_path, capsys, argv, fragment):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"test_id": "x", "kind": "release", "channels": {}}))
    (tmp_path / "bad.csv.gz").write_bytes(gzip.compress(b"time,A\n0,1\n"))
    rec = twin09_path("09.json")  # any valid record
    argv = [a.format(bad=bad, rec=rec) for a in argv]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert fragment in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
