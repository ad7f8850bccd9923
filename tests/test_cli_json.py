"""Strict JSON output of the command line: NaN/inf written as null, every output parseable
by a parser that rejects the non-JSON words NaN and Infinity; lazy imports of the CLI modules."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from dataclasses import replace
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from engine_cases import TEST9, augusta_config

import hbis
from hbis.cli import main
from hbis.io import strict_json
from hbis.cli.simulate import summary_data


def strict_loads(text: str):
    """json.loads that raises on NaN, Infinity and -Infinity."""
    return json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))


def test_strict_loads_rejects_what_plain_json_dumps_writes():
    with pytest.raises(ValueError, match="NaN"):
        strict_loads(json.dumps({"x": float("nan")}))


def test_non_finite_values_become_null_everywhere():
    obj = {
        "nan": float("nan"), "inf": float("inf"), "-inf": -math.inf, "ok": 1.5,
        "np64": np.float64("nan"), "np32": np.float32("inf"), "int": np.int64(3), "flag": np.bool_(True),
        "array": np.array([[1.0, np.nan], [np.inf, -2.0]]), "tuple": (np.nan, 2, "s"),
        "nested": {"deeper": [{"x": np.nan}]}, np.int64(7): "numpy key",
    }
    text = strict_json.dumps(obj, indent=1)
    assert strict_loads(text) == {
        "nan": None, "inf": None, "-inf": None, "ok": 1.5, "np64": None, "np32": None, "int": 3, "flag": True,
        "array": [[1.0, None], [None, -2.0]], "tuple": [None, 2, "s"], "nested": {"deeper": [{"x": None}]},
        "7": "numpy key",
    }


def test_default_hook_results_are_made_strict_too():
    class Odd:
        pass

    text = strict_json.dumps({"a": Odd(), "b": [Odd()]}, default=lambda o: float("nan"))
    assert strict_loads(text) == {"a": None, "b": [None]}
    with pytest.raises(TypeError):
        strict_json.dumps({"a": Odd()})  # no hook: an unknown object is an error, as in json.dumps


def test_nan_in_a_simulation_result_becomes_null():
    res = hbis.simulate(augusta_config(), duration=0.5)
    broken = replace(res, max_kkt_residual=float("nan"), wall_s=float("inf"))
    data = strict_loads(strict_json.dumps(summary_data(broken)))
    assert data["max_kkt_residual"] is None and data["wall_s"] is None
    assert data["energy_balance_error"] == res.energy_balance_error  # finite values unchanged


def test_solvers_json_describes_every_installed_backend(capsys):
    assert main(["solvers", "--json"]) == 0
    listed = strict_loads(capsys.readouterr().out)
    assert [b["name"] for b in listed] == hbis.available_backends()
    by_name = {b["name"]: b for b in listed}
    native = by_name["native"]
    assert native["exact"] and native["compiled"] and native["version"] == metadata.version("hbis")
    assert by_name["proxqp"]["aliases"] == ["proxsuite"]
    assert by_name["osqp"]["defaults"]["eps_abs"] == 1e-10 and not by_name["osqp"]["exact"]
    for b in listed:
        cls = hbis.engine.get_backend(b["name"])
        assert (b["exact"], b["check_tol"], b["defaults"]) == (cls.exact, cls.check_tol, dict(cls.defaults))
        if b["package"] is not None:
            assert b["version"] == metadata.version(b["package"])
    assert by_name["daqp"]["version"] == metadata.version("daqp")


def test_simulate_json_is_the_printed_summary(tmp_path, capsys):
    out = tmp_path / "r.npz"
    assert main(["simulate", str(TEST9), "--duration", "3.0", "--json", "--out", str(out)]) == 0
    data = strict_loads(capsys.readouterr().out)  # nothing else on stdout
    assert main(["simulate", str(TEST9), "--duration", "3.0"]) == 0
    text = capsys.readouterr().out
    ref = hbis.simulate(augusta_config(), duration=3.0)
    u_b = ref.u[:, 0]
    assert data["solver"] == "native" and data["solver_steps"] == {"native": 3000} and data["steps"] == 3000
    assert data["dt_s"] == 0.001
    assert data["base_displacement_m"] == {"start": u_b[0], "peak_abs": np.abs(u_b).max(), "final": u_b[-1]}
    assert data["peak_abs_acceleration_g"] == list(np.abs(ref.a_abs).max(axis=0) / 9.80665)
    assert data["energy_balance_error"] == ref.energy_balance_error
    assert data["base_stick_phases"] == len(ref.stick_phases())
    assert data["wrote"] == [str(out)] and out.exists()
    # the same figures as the text summary, at its printed precision
    assert f"final {data['base_displacement_m']['final'] * 1e3:.2f} mm" in text
    assert f"base stick phases: {data['base_stick_phases']}, at rest from t = {data['at_rest_from_s']:.3f} s" in text
    assert f"first cycle (release to second reversal): {data['first_cycle_s']:.3f} s" in text
    assert f"energy balance error: {data['energy_balance_error']:.2e}" in text


def test_simulate_json_from_the_command_line_parses_strictly():
    proc = subprocess.run([sys.executable, "-m", "hbis", "simulate", str(TEST9), "--solver", "osqp",
                           "--duration", "1.0", "--json"], capture_output=True, text=True, check=True)
    data = strict_loads(proc.stdout)
    assert data["solver"] == "osqp" and data["steps"] == 1000


def test_cli_modules_write_json_only_through_the_strict_helper():
    cli = Path(hbis.__file__).parent / "cli"
    direct = {p.name: n for p in cli.glob("*.py") if p.name != "strict_json.py"
              if (n := len(re.findall(r"(?<![\w.])json\.dumps\(", p.read_text())))}
    assert direct == {}


def test_cli_modules_import_no_heavy_dependency():
    heavy = ("numba", "qpsolvers", "cma", "matplotlib", "dask", "scipy.signal")
    code = ("import argparse, sys, hbis.cli.solvers, hbis.cli.simulate\n"
            "sub = argparse.ArgumentParser().add_subparsers()\n"
            "hbis.cli.solvers.register(sub); hbis.cli.simulate.register(sub)\n"
            f"print([m for m in {heavy!r} if m in sys.modules])")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "[]"
