"""Command-line conventions: --version, exit codes, repeatable list flags, lazy imports."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import hbis
from hbis.cli import build_parser, main

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "augusta_test9.toml"
#: Modules that neither ``import hbis`` nor building the CLI parser may load.
HEAVY = ("numba", "qpsolvers", "cma", "matplotlib", "dask", "scipy.signal")


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"hbis {hbis.__version__}"


def test_usage_error_exits_2(capsys):
    with pytest.raises(SystemExit) as info:
        main(["simulate"])
    assert info.value.code == 2
    assert "usage:" in capsys.readouterr().err


def test_data_and_os_errors_exit_1_with_one_line_naming_the_file(tmp_path, capsys):
    missing = tmp_path / "missing.toml"
    assert main(["simulate", str(missing)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(missing) in err and err.startswith("hbis simulate: error: ")
    # an OSError (a directory where a file is expected) names the path too
    assert main(["simulate", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(tmp_path) in err and "Traceback" not in err


def test_repeated_list_flags_accumulate():
    parser = build_parser()
    args = parser.parse_args(["diagnose", "data", "--train", "A", "--train", "B", "C",
                              "--validate", "D", "--validate", "E", "--scheduler", "sync"])
    assert args.train == ["A", "B", "C"] and args.validate == ["D", "E"]
    assert args.scheduler == "sync"
    assert parser.parse_args(["diagnose", "data"]).scheduler == "local"
    args = parser.parse_args(["earthquake", str(EXAMPLE), "a.AT2", "b.AT2", "c.csv"])
    assert args.records == [Path("a.AT2"), Path("b.AT2"), Path("c.csv")]


@pytest.mark.parametrize("code", [
    "import hbis",
    "import hbis.cli; hbis.cli.build_parser()",
    "import hbis.config, hbis.engine, hbis.signal, hbis.earthquake, hbis.model",
])
def test_heavy_modules_are_imported_lazily(code):
    check = f"import sys; {code}; print([m for m in {HEAVY!r} if m in sys.modules])"
    proc = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_lazy_names_resolve():
    from hbis.engine import Release, simulate_model
    from hbis.signal import process_test

    assert hbis.simulate is hbis.engine.simulate and hbis.HbisError is hbis.errors.HbisError
    assert callable(simulate_model) and Release(0.1).u0_m == 0.1 and callable(process_test)
    assert set(hbis.__all__) <= set(dir(hbis))
    with pytest.raises(AttributeError):
        hbis.no_such_name  # noqa: B018
