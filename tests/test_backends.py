"""Cross-solver convergence: every installed backend against the native exact solver."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from dataclasses import replace
from engine_cases import augusta_config

import hbis
from hbis.engine import GroundAcceleration
from hbis.engine import backends
from hbis.engine.backends import BACKENDS, Backend, available_backends, get_backend, register_backend
from hbis.errors import SolverNotFound, StepError

#: required agreement with native (m); every other installed backend is reported
BOUNDS = {"daqp": 1e-6, "proxqp": 1e-6, "osqp": 1e-6, "clarabel": 1e-5}
#: bound for the other backends (reported, and checked loosely)
OTHER = 1e-5


def _quake():
    rng = np.random.default_rng(7)
    acc = np.convolve(rng.standard_normal(800), np.ones(8) / 8, mode="same") * 3.0  # m/s², 8 s
    return GroundAcceleration(0.01, acc)


@pytest.fixture(scope="module")
def cases():
    cfg = augusta_config()
    quake = replace(cfg, load=_quake(), duration=8.0)
    return {"test9": (cfg, hbis.simulate(cfg)), "quake": (quake, hbis.simulate(quake))}


@pytest.mark.parametrize("name", [n for n in available_backends() if n != "native"])
@pytest.mark.parametrize("case", ["test9", "quake"])
def test_backend_agrees_with_native(name, case, cases):
    cfg, ref = cases[case]
    res = hbis.simulate(cfg, solver=name)
    dev = np.abs(res.u - ref.u).max()
    print(f"{case}: {name} max |u - u_native| = {dev:.2e} m, max KKT residual {res.max_kkt_residual:.1e}")
    assert dev <= BOUNDS.get(name, OTHER)
    assert res.solver == name


def test_unknown_solver_lists_available():
    with pytest.raises(SolverNotFound, match="available: native"):
        get_backend("gurobi")
    assert get_backend("proxsuite").name == "proxqp"


class _Broken(Backend):
    name = "broken"

    def __init__(self, P, lb, ub, options):
        self.n = P.shape[0]

    def solve(self, q, x0, lb, ub):
        return np.zeros(self.n), False


class _Sloppy(_Broken):
    name = "sloppy"

    def solve(self, q, x0, lb, ub):
        return np.zeros(self.n), True  # claims success with a wrong answer


def test_failed_or_inaccurate_step_raises_naming_step_time_solver(monkeypatch):
    monkeypatch.setitem(BACKENDS, "broken", _Broken)
    monkeypatch.setitem(BACKENDS, "sloppy", _Sloppy)
    cfg = augusta_config()
    with pytest.raises(StepError, match=r"step 0 \(t = 0.001000 s\): solver broken"):
        hbis.simulate(cfg, solver="broken")
    with pytest.raises(StepError, match="sloppy failed or was inaccurate"):
        hbis.simulate(cfg, solver="sloppy")


def test_fallback_chain_takes_over(monkeypatch):
    monkeypatch.setitem(BACKENDS, "broken", _Broken)
    cfg = replace(augusta_config(), fallback=("daqp",), duration=1.0)
    res = hbis.simulate(cfg, solver="broken")
    ref = hbis.simulate(cfg)
    assert res.solver_steps["daqp"] == 1000 and res.solver_steps["broken"] == 0
    assert np.abs(res.u - ref.u).max() <= 1e-9


def test_backend_tolerances_are_overridable_from_config():
    cfg = replace(augusta_config(), duration=2.0)
    ref = hbis.simulate(cfg)
    tight = hbis.simulate(cfg, solver="osqp")
    loose = hbis.simulate(replace(cfg, options={"osqp": {"eps_abs": 1e-3, "eps_rel": 1e-3, "polishing": False,
                                                         "check_tol": 1.0}}), solver="osqp")
    d_tight, d_loose = (np.abs(r.u - ref.u).max() for r in (tight, loose))
    print("osqp default vs loose deviation:", d_tight, d_loose)
    assert d_loose > 100 * d_tight


@pytest.fixture
def registry():
    """Restore the registry (classes, installed table, aliases) after the test."""
    saved = [(d, dict(d)) for d in (backends._CLASSES, backends._table(), backends.ALIASES)]
    yield
    for d, copy in saved:
        d.clear()
        d.update(copy)


class _Enumerate(Backend):
    """Exact box-QP solver independent of the native one: every pattern (lower,
    free, upper) of the unknowns, kept where the KKT conditions hold (unique
    for positive definite P)."""

    name = "enumerate"
    exact = True
    check_tol = 1e-9
    aliases = ("brute",)

    def __init__(self, P, lb, ub, options):
        self.P = np.array(P)

    def solve(self, q, x0, lb, ub):
        import itertools

        P, m = self.P, q.size
        for pattern in itertools.product((-1, 0, 1), repeat=m):
            s = np.array(pattern)
            x = np.where(s < 0, lb, np.where(s > 0, ub, 0.0))
            free = (s == 0) & (lb < ub)
            x[~free & (s == 0)] = lb[~free & (s == 0)]
            if free.any():
                fixed = ~free
                x[free] = np.linalg.solve(P[np.ix_(free, free)], -(q[free] + P[np.ix_(free, fixed)] @ x[fixed]))
            g = P @ x + q
            tol = 1e-12 * (1 + np.abs(q).max())
            if (np.all(x >= lb - 1e-12) and np.all(x <= ub + 1e-12) and np.all(g[(s < 0) & (lb < ub)] >= -tol)
                    and np.all(g[(s > 0) & (lb < ub)] <= tol)):
                return x, True
        return np.full(m, np.nan), False


def test_registered_backend_is_one_class_and_agrees_with_native(registry):
    assert register_backend(_Enumerate) is _Enumerate
    assert "enumerate" in available_backends() and get_backend("brute") is _Enumerate
    info = backends.describe("enumerate")
    assert info.exact and not info.compiled and info.check_tol == 1e-9 and info.aliases == ("brute",)
    cfg = replace(augusta_config(), duration=2.0)
    ref = hbis.simulate(cfg)
    res = hbis.simulate(cfg, solver="enumerate")
    dev = np.abs(res.u - ref.u).max()
    print(f"enumerate: max |u - u_native| = {dev:.2e} m, max KKT residual {res.max_kkt_residual:.1e}")
    assert res.solver == "enumerate" and dev <= 1e-9
    with pytest.raises(ValueError, match="already registered"):
        register_backend(_Enumerate)
    with pytest.raises(ValueError, match="only the compiled loop's own solver"):
        register_backend(type("Fake", (backends.NativeBackend,), {"name": "fake"}))


def test_native_heads_the_chain_by_its_compiled_flag():
    native = get_backend("native")
    assert native.compiled and native.exact
    assert [name for name in available_backends() if get_backend(name).compiled] == ["native"]
    assert available_backends()[0] == "native"


def test_backends_emit_no_warnings_and_session_warnings_are_not_silenced(registry):
    cfg = replace(augusta_config(), duration=0.5)
    for name in available_backends():
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            hbis.simulate(cfg, solver=name)
        assert [str(w.message) for w in caught] == [], name

    class Loud(backends.DaqpBackend):
        name = "loud"

        def solve(self, q, x0, lb, ub):
            warnings.warn("loud backend", RuntimeWarning)
            return super().solve(q, x0, lb, ub)

    register_backend(Loud)
    with pytest.warns(RuntimeWarning, match="loud backend"):
        hbis.simulate(cfg, solver="loud")


def test_importing_the_registry_imports_no_solver():
    import subprocess
    import sys

    code = ("import sys, hbis.engine.backends as b; b.get_backend('native'); "
            "print(sorted(m for m in ('qpsolvers', 'osqp', 'daqp', 'numba', 'scipy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
