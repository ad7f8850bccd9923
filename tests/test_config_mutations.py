"""Bad configs through ``hbis simulate``: a clear one-line error or a finite result, never a traceback.

A seeded generator mutates ``examples/augusta_test9.toml`` (numbers made negative, zero, NaN,
inf, huge, tiny, scaled, turned into strings, booleans, lists or tables; keys deleted, renamed
or added; arrays shortened, lengthened or emptied; tables deleted, duplicated or replaced by a
value) and runs each mutant in-process through :func:`hbis.cli.main` with a short simulated
time.  Each case must end in exactly one of two ways:

* exit 0, and every array of the written ``.npz`` finite;
* exit 1 and one line on stderr, ``hbis simulate: error: ...``, that names the mutated key
  (or its table), without a traceback.

A watchdog (:func:`faulthandler.dump_traceback_later`) ends the run with the stack of a case
that hangs; a case slower than :data:`CASE_LIMIT_S` fails.
"""

from __future__ import annotations

import copy
import faulthandler
import math
import random
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from hbis.cli import main

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "augusta_test9.toml"
#: Mutants generated (seeded) and the seed.
N_CASES, SEED = 240, 20240610
#: Simulated time of each run, s (``--duration``): a release of the example takes ~200 steps.
DURATION_S = 0.2
#: A case slower than this fails (the first run of a device topology compiles its kernels,
#: ~15 s, more on a loaded machine); the watchdog ends the whole run after WATCHDOG_S.
CASE_LIMIT_S, WATCHDOG_S = 90.0, 300.0

#: Replacement values of a number: (label, value).
NUMBER_EDITS = [
    ("negative", lambda x: -abs(x) if x else -1.0),
    ("zero", lambda x: 0 if isinstance(x, int) else 0.0),
    ("nan", lambda x: math.nan),
    ("inf", lambda x: math.inf),
    ("-inf", lambda x: -math.inf),
    ("huge", lambda x: 1e300),
    ("-huge", lambda x: -1e300),
    ("big int", lambda x: 10**18),
    ("tiny", lambda x: 1e-300),
    ("subnormal", lambda x: 5e-324),
    ("scaled up", lambda x: x * 10.0 ** random.uniform(1, 8) if x else 1e6),
    ("scaled down", lambda x: x * 10.0 ** -random.uniform(1, 8) if x else 1e-6),
    ("string", lambda x: "abc"),
    ("numeric string", lambda x: str(x)),
    ("bool", lambda x: True),
    ("list", lambda x: [x]),
    ("table", lambda x: {"value": x}),
    ("float of int", lambda x: float(x) + 0.5),
]


def _toml_scalar(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return repr(x)
    if isinstance(x, str):
        return '"' + x.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(x, list):
        return "[" + ", ".join(_toml_scalar(v) for v in x) + "]"
    if isinstance(x, dict):
        return "{" + ", ".join(f"{_key(k)} = {_toml_scalar(v)}" for k, v in x.items()) + "}"
    raise TypeError(x)


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else _toml_scalar(k)


def to_toml(data: dict, prefix: str = "") -> str:
    """A minimal TOML writer: tables, arrays of tables, inline values (enough for the configs)."""
    lines, tables = [], []
    for k, v in data.items():
        if isinstance(v, dict):
            tables.append((k, v, False))
        elif isinstance(v, list) and v and all(isinstance(e, dict) for e in v):
            tables.append((k, v, True))
        else:
            lines.append(f"{_key(k)} = {_toml_scalar(v)}")
    out = "\n".join(lines) + "\n"
    for k, v, is_array in tables:
        name = f"{prefix}{_key(k)}"
        for item in (v if is_array else [v]):
            out += f"\n[[{name}]]\n" if is_array else f"\n[{name}]\n"
            out += to_toml(item, name + ".")
    return out


def _leaves(node, path=()):
    """Paths of every value (numbers, strings, arrays and their elements, tables)."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield path + (k,), v
            yield from _leaves(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield path + (i,), v
            yield from _leaves(v, path + (i,))


def _parent(data, path):
    node = data
    for p in path[:-1]:
        node = node[p]
    return node


def _name(path) -> str:
    """The innermost key of a path (what the error must name)."""
    return next(p for p in reversed(path) if isinstance(p, str))


def mutate(base: dict, rng: random.Random) -> tuple[dict, str, tuple[str, ...]]:
    """One random mutant: (config, description, names of which the error message must name one)."""
    data = copy.deepcopy(base)
    leaves = list(_leaves(data))
    path, value = rng.choice(leaves)
    parent, last = _parent(data, path), path[-1]
    key = _name(path)
    tables = [p for p, v in leaves if isinstance(v, dict)] + [()]
    table_names = tuple(str(p) for p in path if isinstance(p, str))
    kind = rng.random()
    if isinstance(value, (int, float)) and not isinstance(value, bool) and kind < 0.7:
        label, edit = rng.choice(NUMBER_EDITS)
        random.seed(rng.random())
        parent[last] = edit(value)
        return data, f"{path}: {label} ({parent[last]!r})", (key,) + table_names
    if isinstance(value, list) and kind < 0.7:
        label = rng.choice(["shortened", "lengthened", "emptied", "nested", "strings"])
        if label == "shortened":
            del value[-1]
        elif label == "lengthened":
            value.append(copy.deepcopy(value[-1]) if value else 1.0)
        elif label == "emptied":
            value.clear()
        elif label == "nested":
            parent[last] = [value]
        else:
            parent[last] = [str(v) for v in value]
        return data, f"{path}: {label}", (key,) + table_names
    if isinstance(value, str) and kind < 0.7:
        parent[last] = rng.choice(["", "nonsense", 1.0, 7, ["native"], True])
        return data, f"{path}: replaced by {parent[last]!r}", (key,) + table_names
    choice = rng.choice(["delete", "rename", "unknown key", "delete table", "duplicate", "table to value"])
    if choice == "delete" and isinstance(parent, dict):
        del parent[last]
        return data, f"{path}: deleted", (key,) + table_names
    if choice == "rename" and isinstance(parent, dict):
        parent[str(last) + "x"] = parent.pop(last)
        return data, f"{path}: renamed {last}x", (key,) + table_names
    if choice == "duplicate":
        items = [(p, v) for p, v in leaves if isinstance(v, list) and v and isinstance(v[0], dict)]
        p, v = rng.choice(items)
        v.append(copy.deepcopy(rng.choice(v)))
        return data, f"{p}: a table duplicated", (_name(p),)
    tpath = rng.choice(tables)
    table = _parent(data, tpath + ("",)) if tpath else data
    if choice == "delete table" and tpath:
        holder = _parent(data, tpath)
        del holder[tpath[-1]]
        return data, f"{tpath}: table deleted", tuple(str(p) for p in tpath if isinstance(p, str)) + ("table",)
    if choice == "table to value" and tpath:
        _parent(data, tpath)[tpath[-1]] = 3.0
        return data, f"{tpath}: table replaced by 3.0", tuple(str(p) for p in tpath if isinstance(p, str))
    table["frobnicate_kN"] = 1.0
    names = tuple(str(p) for p in tpath if isinstance(p, str)) + ("frobnicate_kN",)
    return data, f"{tpath}: unknown key frobnicate_kN", names


def _cases() -> list[tuple[str, dict, tuple[str, ...]]]:
    base = tomllib.loads(EXAMPLE.read_text())
    rng = random.Random(SEED)
    out = [(desc, cfg, names) for cfg, desc, names in (mutate(base, rng) for _ in range(N_CASES))]
    # the cases that once ran to non-finite results or a traceback, always included
    for key, value in (("axial_load_kN", 1e300), ("mu_percent", 1e300)):
        cfg = copy.deepcopy(base)
        cfg["model"]["sliders"][0][key] = value
        out.append((f"sliders #1 {key} = {value}", cfg, (key,)))
    for value in (1e-300, 1e-7, 5e-324):
        cfg = copy.deepcopy(base)
        cfg["time"]["dt_s"] = value
        out.append((f"dt_s = {value}", cfg, ("dt_s",)))
    cfg = copy.deepcopy(base)
    cfg["time"]["duration_s"] = 1e12
    out.append(("duration_s = 1e12", cfg, ("duration_s",)))
    return out


CASES = _cases()
#: Messages that name no key but the problem itself (the result of valid-looking magnitudes).
KEYLESS = ("non-finite", "not positive definite")
OUTCOMES: dict[str, int] = {"ran": 0, "rejected": 0}


@pytest.mark.parametrize("desc, cfg, names", CASES, ids=[f"{i:03d}" for i in range(len(CASES))])
def test_mutated_config_runs_finite_or_fails_with_one_line(tmp_path, capsys, desc, cfg, names):
    path = tmp_path / "mutant.toml"
    path.write_text(to_toml(cfg))
    out = tmp_path / "res.npz"
    faulthandler.dump_traceback_later(WATCHDOG_S, exit=True, file=sys.__stderr__)
    start = time.perf_counter()
    try:
        code = main(["simulate", str(path), "--duration", str(DURATION_S), "--out", str(out)])
    finally:
        faulthandler.cancel_dump_traceback_later()
    elapsed = time.perf_counter() - start
    err = capsys.readouterr().err
    assert elapsed < CASE_LIMIT_S, f"{desc}: {elapsed:.1f} s"
    assert "Traceback" not in err, desc
    if code == 0:
        OUTCOMES["ran"] += 1
        with np.load(out) as z:
            for k in z.files:
                if z[k].dtype.kind == "f":
                    assert np.all(np.isfinite(z[k])), f"{desc}: {k} not finite"
            assert z["time"].size == round(DURATION_S / float(z["time"][1] - z["time"][0])) + 1
    else:
        OUTCOMES["rejected"] += 1
        assert code == 1, f"{desc}: exit {code}: {err}"
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("hbis simulate: error: "), f"{desc}: {err}"
        assert str(path) in lines[0], f"{desc}: the message names no file: {err}"
        assert any(n in lines[0] for n in names + KEYLESS), f"{desc}: the message names none of {names}: {err}"
        assert not out.exists()


def test_generator_covers_every_kind_of_edit():
    """The seeded set holds both outcomes' inputs: valid mutants and each kind of invalid one."""
    descs = " ".join(d for d, _, _ in CASES)
    for label in ("negative", "zero", "nan", "inf", "huge", "tiny", "string", "list", "deleted",
                  "shortened", "unknown key", "renamed", "table"):
        assert label in descs, label
    assert len(CASES) >= 200


def test_step_count_limits_name_the_time_keys(monkeypatch):
    from hbis.config import MAX_STEPS, check_steps
    from hbis.errors import ConfigError

    assert check_steps(0.001, 6.0) == 6000
    with pytest.raises(ConfigError, match=r"dt_s.*more than the 1e\+08"):
        check_steps(6.0 / (MAX_STEPS + 10), 6.0)
    with pytest.raises(ConfigError, match="shorter than one step"):
        check_steps(0.01, 0.001)
    # histories larger than the memory left: 1e7 steps of the example, 4 DOFs, one rubber group
    # (one bearing type) and one friction group (its three slider types all on the base, lumped):
    # 2·8·(1e7 + 1)·(5·4 + 4·1 + 3·1 + 12) bytes = 6.24e9 bytes = 5.8 GiB
    import hbis
    import hbis.config as config

    building = hbis.load_config(EXAMPLE).building
    monkeypatch.setattr(config, "_available_memory_bytes", lambda: 6_000_000_000)
    with pytest.raises(ConfigError, match=r"duration_s / \[time\] dt_s = 10000000 time steps would need about 5\.8 GiB"):
        check_steps(1e-6, 10.0, building)
    monkeypatch.setattr(config, "_available_memory_bytes", lambda: 6_500_000_000)
    assert check_steps(1e-6, 10.0, building) == 10_000_000


def test_step_count_is_checked_on_the_duration_that_runs(tmp_path, capsys):
    """A file whose own [time] asks for too many steps still runs with a short ``--duration``, and
    is refused, naming the file and the key, without it: 1e6 s / 0.001 s = 1e9 steps > 1e8."""
    cfg = tomllib.loads(EXAMPLE.read_text())
    cfg["time"]["duration_s"] = 1e6
    path = tmp_path / "long.toml"
    path.write_text(to_toml(cfg))
    out = tmp_path / "res.npz"
    assert main(["simulate", str(path), "--duration", "0.05", "--out", str(out)]) == 0
    with np.load(out) as z:
        assert z["time"].size == 51  # 0.05 s / 0.001 s steps, and the initial state
    capsys.readouterr()
    assert main(["simulate", str(path)]) == 1
    err = capsys.readouterr().err
    assert str(path) in err and "[time] duration_s / [time] dt_s = 1000000.0 / 0.001 = 1e+09 time steps" in err


def test_non_finite_result_is_refused_before_writing():
    import dataclasses

    import hbis
    from hbis.engine.timeloop import check_finite
    from hbis.errors import ConfigError

    res = hbis.simulate(hbis.load_config(EXAMPLE), duration=0.05)
    check_finite(res)
    u = res.u.copy()
    u[20, 2] = np.nan
    bad = dataclasses.replace(res, u=u)
    with pytest.raises(ConfigError, match=rf"non-finite u from t = {res.time[20]:.6g} s"):
        check_finite(bad, "x.toml: ")


def test_model_classes_reject_overflowing_products_and_strings():
    from hbis.errors import ModelError
    from hbis.model import BilinearBearing, CoulombSliders

    with pytest.raises(ModelError, match=r"mu·axial_load_kN·count overflows"):
        CoulombSliders(1.0, 1e306, 1000)  # 1e309: beyond the float range
    with pytest.raises(ModelError, match=r"F_y\) overflows"):
        BilinearBearing(2.0, 1.0, 1e308, 10)  # F_y = 10·1e308·2/(2 − 1)
    with pytest.raises(ModelError, match="must be a number"):
        CoulombSliders("0.01", 100.0)
    assert CoulombSliders(0.0113, 750.0, 4).F_f0 == pytest.approx(33.9, rel=1e-12)  # 0.0113 · 750 kN · 4 by hand
