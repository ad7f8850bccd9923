"""Cross-solver convergence: every installed backend against the native exact solver."""

from __future__ import annotations

import numpy as np
import pytest
from dataclasses import replace
from engine_cases import augusta_config

import hbis
from hbis.engine import GroundAcceleration
from hbis.engine.backends import BACKENDS, Backend, available_backends, get_backend
from hbis.errors import SolverNotFound, StepError

#: required agreement with native (m); every other installed backend is reported
BOUNDS = {"daqp": 1e-6, "proxqp": 1e-6, "osqp": 1e-6, "clarabel": 1e-5}
#: bound for the backends the issue does not name (reported, and checked loosely)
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


class _Broken:
    def __init__(self, P, lb, ub, options):
        self.n = P.shape[0]

    def solve(self, q, x0, lb, ub):
        return np.zeros(self.n), False


class _Sloppy(_Broken):
    def solve(self, q, x0, lb, ub):
        return np.zeros(self.n), True  # claims success with a wrong answer


def test_failed_or_inaccurate_step_raises_naming_step_time_solver(monkeypatch):
    monkeypatch.setitem(BACKENDS, "broken", Backend("broken", _Broken))
    monkeypatch.setitem(BACKENDS, "sloppy", Backend("sloppy", _Sloppy))
    cfg = augusta_config()
    with pytest.raises(StepError, match=r"step 0 \(t = 0.001000 s\): solver broken"):
        hbis.simulate(cfg, solver="broken")
    with pytest.raises(StepError, match="sloppy failed or was inaccurate"):
        hbis.simulate(cfg, solver="sloppy")


def test_fallback_chain_takes_over(monkeypatch):
    monkeypatch.setitem(BACKENDS, "broken", Backend("broken", _Broken))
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
