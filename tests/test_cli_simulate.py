"""``hbis simulate`` / ``hbis solvers`` and config errors: messages, exit codes, no tracebacks."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from engine_cases import TEST9, augusta_config

import hbis
from hbis.cli import main
from hbis.errors import ConfigError


def test_simulate_writes_npz_with_required_keys(tmp_path, capsys):
    out = tmp_path / "t9.npz"
    assert main(["simulate", str(TEST9), "--dt", "0.002", "--out", str(out), "--plot", str(tmp_path / "t9.png")]) == 0
    text = capsys.readouterr().out
    assert "base stick phases" in text and "first cycle" in text
    data = np.load(out)
    for key in ("time", "u", "v", "a", "a_abs", "F_e", "F_p", "F_f", "energy_balance_error"):
        assert key in data
    assert data["u"].shape == (3001, 4)
    ref = hbis.simulate(augusta_config(), dt=0.002)
    assert np.array_equal(data["u"], ref.u)
    assert (tmp_path / "t9.png").stat().st_size > 10_000


def test_solvers_lists_native_and_installed(capsys):
    assert main(["solvers"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("native")
    assert "daqp" in text


def _bad(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


GOOD = TEST9.read_text()


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace("k1_kN_per_m = 600.0", "k1_kN_per_m = 3000.0"), "k1 must be < k0"),
    (lambda s: s.replace("Q_kN = 40.2", "Q_kN = -1"), "Q_kN must be >= 0"),
    (lambda s: s.replace("base_mass_t = 797.5", "base_mass_t = 797.5\nbase_mas = 1"), "unknown key"),
    (lambda s: s.replace('name = "native"', 'name = "nosuch"'), r"\[solver\] name: unknown or uninstalled solver 'nosuch'"),
    (lambda s: s.replace("dt_s = 0.001", 'dt_s = "fast"'), "dt_s must be a number"),
    (lambda s: s.replace("masses_t = [733.3, 589.5, 279.6]", "masses_t = [733.3, -589.5, 279.6]"), r"masses_t\[1\]"),
    (lambda s: s.replace('kind = "release"', 'kind = "quake"'), "kind must be"),
    (lambda s: s.replace("[time]", "[time"), "invalid TOML"),
])
def test_config_errors_name_file_and_key(tmp_path, edit, message):
    path = _bad(tmp_path, edit(GOOD))
    with pytest.raises(ConfigError, match=message) as info:  # solver names: checked when simulated
        hbis.simulate(hbis.load_config(path), duration=0.01)
    assert str(path) in str(info.value)


def test_cli_error_is_one_message_and_exit_1(tmp_path):
    path = _bad(tmp_path, GOOD.replace("Q_kN = 40.2", "Q_kN = -1"))
    proc = subprocess.run([sys.executable, "-m", "hbis", "simulate", str(path)], capture_output=True, text=True)
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr
    assert "Q_kN must be >= 0" in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "hbis", "simulate", str(TEST9), "--solver", "gurobi"],
                          capture_output=True, text=True)
    assert proc.returncode == 1 and "available: native" in proc.stderr and "Traceback" not in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "hbis", "simulate", str(tmp_path / "missing.toml")],
                          capture_output=True, text=True)
    assert proc.returncode == 1 and "no such config file" in proc.stderr


def test_keyword_overrides_win_over_file():
    cfg = augusta_config()
    res = hbis.simulate(cfg, dt=0.002, duration=1.0, solver="daqp")
    assert res.time[-1] == pytest.approx(1.0) and res.dt == pytest.approx(0.002) and res.solver == "daqp"
