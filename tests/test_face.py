"""The package face: one ``simulate`` (a Building from Python or a config, the same time loop),
keyword overrides over the file, and every face name resolving to its documented function."""

from __future__ import annotations

import dataclasses
import inspect
import subprocess
import sys

import numpy as np
import pytest
from conftest import shared_path
from engine_cases import TEST9, augusta_config

import hbis
from hbis.errors import ConfigError, ModelError

HEAVY = ("numba", "qpsolvers", "cma", "matplotlib", "dask", "scipy.signal")
FIELDS = ("time", "u", "v", "a", "a_abs", "F_e", "F_h", "F_p", "u_p", "F_f", "F_f_mean", "stick")


def augusta_building() -> hbis.Building:
    """The building of ``examples/augusta_test9.toml`` written in Python (Table 4.3)."""
    ss = hbis.Superstructure.from_modal(
        [733.3, 589.5, 279.6], [4.1, 12.8, 19.9], [0.0352, 0.0697, 0.0280],
        [[0.452, -0.713, 0.638], [0.812, -0.090, -1.026], [1.000, 1.000, 1.000]])
    bearings = (hbis.BilinearBearing(2116.0, 600.0, 40.2, count=16),)
    sliders = tuple(hbis.CoulombSliders(1.13 / 100.0, n, count=c) for n, c in ((750.0, 4), (900.0, 12), (25.0, 4)))
    return hbis.Building(797.5, ss, bearings, sliders)


def assert_same(a, b):
    for name in FIELDS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.energy_balance_error == b.energy_balance_error and a.solver == b.solver


@pytest.fixture(scope="module")
def from_python():
    return hbis.simulate(augusta_building(), hbis.Release(0.1011, 0.02), dt=0.001, duration=6.0)


def test_building_from_python_equals_the_config_bitwise(from_python):
    assert_same(from_python, hbis.simulate(augusta_config()))


def test_building_from_python_matches_the_independent_reference(from_python):
    # the energy balance closes (Eq 4.37), and the event-driven reference of test 9 agrees to 0.01 mm
    assert from_python.energy_balance_error <= 1e-5
    assert np.all(from_python.u[0] == 0.1011) and from_python.time[-1] == pytest.approx(6.0)
    ref = np.load(shared_path("reference", "test09_free.npz"))
    assert np.abs(from_python.u - ref["u"][: from_python.time.size]).max() <= 1e-5


def test_keyword_overrides_win_over_the_file():
    cfg, building = augusta_config(), augusta_building()
    assert_same(hbis.simulate(cfg, dt=0.002, duration=1.0),
                hbis.simulate(building, hbis.Release(0.1011, 0.02), dt=0.002, duration=1.0))
    res = hbis.simulate(cfg, hbis.Release(0.05, 0.0), duration=0.5)
    assert np.all(res.u[0] == 0.05) and res.dt == pytest.approx(0.001) and res.time[-1] == pytest.approx(0.5)
    if "daqp" in hbis.available_backends():
        assert hbis.simulate(cfg, duration=0.2, solver="daqp").solver == "daqp"
    # a backend the file names is checked when simulated, naming the file and the key ...
    bad = dataclasses.replace(cfg, solver="nosuch", fallback=("alsonot",))
    with pytest.raises(ConfigError, match=r"augusta_test9\.toml: \[solver\] name: unknown or uninstalled solver"):
        hbis.simulate(bad, duration=0.2)
    with pytest.raises(ConfigError, match=r"\[solver\] fallback: unknown or uninstalled solver 'alsonot'"):
        hbis.simulate(bad, duration=0.2, solver="native")
    # ... and the keywords replace it
    assert hbis.simulate(bad, duration=0.2, solver="native", fallback=()).solver == "native"
    with pytest.raises(ConfigError, match=r"augusta_test9\.toml: duration / \[time\] dt_s"):
        hbis.simulate(cfg, duration=1e9)


def test_a_building_needs_its_load_and_step():
    building = augusta_building()
    with pytest.raises(TypeError, match="load"):
        hbis.simulate(building, dt=0.001, duration=1.0)
    with pytest.raises(TypeError, match="dt"):
        hbis.simulate(building, hbis.Release(0.1), duration=1.0)
    with pytest.raises(TypeError, match="duration"):
        hbis.simulate(building, hbis.Release(0.1), dt=0.001)
    with pytest.raises(TypeError, match="Building or a Config"):
        hbis.simulate("examples/augusta_test9.toml")
    with pytest.raises(ConfigError, match="duration / dt"):
        hbis.simulate(building, hbis.Release(0.1), dt=1e-9, duration=1e3)
    quake = hbis.GroundAcceleration(0.01, np.sin(np.arange(101) * 0.3))
    res = hbis.simulate(building, quake, dt=0.005)  # a record runs to its end by default
    assert res.time[-1] == pytest.approx(quake.duration)
    assert_same(res, hbis.simulate(augusta_config(), quake, dt=0.005, duration=quake.duration))


def test_a_non_finite_result_from_a_building_is_a_model_error(monkeypatch):
    from hbis.engine import timeloop

    real = timeloop.simulate_model

    def poisoned(*args):
        res = real(*args)
        u = res.u.copy()
        u[3, 0] = np.inf
        return dataclasses.replace(res, u=u)

    monkeypatch.setattr(timeloop, "simulate_model", poisoned)
    with pytest.raises(ModelError, match="non-finite u"):
        hbis.simulate(augusta_building(), hbis.Release(0.1), dt=0.001, duration=0.01)
    with pytest.raises(ConfigError, match="augusta_test9.toml: the simulation gave a non-finite u"):
        hbis.simulate(augusta_config(), duration=0.01)


def test_face_names_resolve_to_the_documented_functions(monkeypatch):
    import hbis.config
    import hbis.earthquake.response
    import hbis.engine
    import hbis.engine.timeloop
    import hbis.identify.pipeline
    import hbis.model
    import hbis.signal.process

    assert hbis.simulate is hbis.engine.simulate is hbis.engine.timeloop.simulate
    assert hbis.process is hbis.signal.process.process_test
    assert hbis.SimulationResult is hbis.engine.SimulationResult
    assert hbis.ProcessedTest is hbis.signal.process.ProcessedTest
    assert hbis.BuildingIdentification is hbis.identify.pipeline.BuildingIdentification
    assert hbis.StudyResult is hbis.earthquake.response.StudyResult
    for name in ("Building", "Superstructure", "BilinearBearing", "CoulombSliders", "VelocityDependentSliders",
                 "ViscousDamper", "Release", "GroundAcceleration", "ForceHistory"):
        assert getattr(hbis, name) is getattr(hbis.model, name), name
    assert hbis.Release is hbis.engine.Release and hbis.Release.__module__ == "hbis.model.loads"
    assert hbis.load_config is hbis.config.load_config and hbis.Config is hbis.config.Config
    # identify and earthquake are the subpackages, called as their jobs (looked up at each call)
    jobs = {"identify": (hbis.identify.pipeline, "identify_building"),
            "earthquake": (hbis.earthquake.response, "run_study")}
    for name, (module, function) in jobs.items():
        package = getattr(hbis, name)
        assert package is sys.modules[f"hbis.{name}"] and callable(package)
        assert inspect.signature(package) == inspect.signature(getattr(module, function))
        monkeypatch.setattr(module, function, lambda *a, **k: (function, a, k))
        assert package("x", runs=2) == (function, ("x",), {"runs": 2})
    assert hbis.identify.stage1.__name__ == "hbis.identify.stage1"
    import hbis.loop.dataset

    assert hbis.diagnose is hbis.loop.dataset.diagnose_dataset and "diagnose" in hbis.__all__
    assert set(hbis.__all__) <= set(dir(hbis))


@pytest.mark.parametrize("code", [
    "import hbis.identify.stage1, hbis; assert callable(hbis.identify) and hbis.identify.stage1",
    "import hbis; from hbis import identify; import hbis.identify.pipeline as p; assert identify is hbis.identify"
    " and callable(identify) and p.identify_building",
    "import hbis.earthquake.code, hbis; assert callable(hbis.earthquake) and hbis.earthquake.code",
])
def test_job_packages_are_callable_whoever_imports_them_first(code):
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_reading_a_config_imports_no_engine_and_no_backend():
    code = (f"import sys, hbis; cfg = hbis.load_config({str(TEST9)!r}); cfg.building.assemble(); "
            "names = [m for m in sys.modules if m.startswith('hbis.engine') or m in {HEAVY!r}]; print(names)"
            .replace("{HEAVY!r}", repr(HEAVY)))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


@pytest.mark.parametrize("name", ["SimulationResult", "ProcessedTest", "BuildingIdentification", "StudyResult"])
def test_result_dataclasses_document_every_field(name):
    cls = getattr(hbis, name)
    doc = inspect.getdoc(cls)
    documented = set()
    for line in doc.split("Attributes", 1)[1].splitlines():
        if line and not line.startswith(" ") and " : " in line:
            documented |= {n.strip() for n in line.split(" : ")[0].split(",")}
    fields = {f.name for f in dataclasses.fields(cls) if not f.name.startswith("_")}
    assert fields <= documented, sorted(fields - documented)
