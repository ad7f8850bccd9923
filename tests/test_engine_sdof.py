"""Rigid-superstructure SDOF (Eq 3.3) against the exact piecewise solution."""

from __future__ import annotations

import numpy as np
import pytest
from engine_cases import order, rigid_building
from oracles.sdof_piecewise import (augusta_rigid_case, evaluate, low_friction_case, simulate,
                                    stick_slip_case)

from hbis.engine import ForceHistory, Release, simulate_model

STEPS = (0.004, 0.002, 0.001, 0.0005, 0.00025)


def _errors(case, t_end, engine_load):
    exact = simulate(case.system, case.initial, case.load, t_end=t_end, dt=min(STEPS))
    errs = []
    for h in STEPS:
        res = simulate_model(rigid_building(case.system), engine_load, h, t_end)
        ref = evaluate(exact, res.time)
        errs.append(np.max(np.abs(res.u[:, 0] - ref.u)))
    return np.array(errs)


def _triangular_push(case, t_end):
    t = np.arange(0, t_end + 1e-12, 1e-4)
    return ForceHistory(1e-4, case.load(t)[:, None])


def test_augusta_rigid_release_within_1e_5_m_at_1ms():
    case = augusta_rigid_case()
    assert case.initial.u == pytest.approx(0.1011)
    errs = _errors(case, 6.0, Release(0.1011, 0.02))
    print("rigid test 9: max |u - u_exact| (m) at h =", dict(zip(STEPS, errs)), "orders", order(errs, STEPS))
    assert errs[STEPS.index(0.001)] <= 1e-5


def test_order_two_when_every_reversal_sticks():
    case = stick_slip_case()
    errs = _errors(case, 20.0, _triangular_push(case, 20.0))
    p = order(errs, STEPS)
    print("stick-slip case: errors", errs, "orders", p)
    assert 1.6 <= np.median(p) <= 2.6


def test_order_two_with_direct_reversals_thanks_to_event_substeps():
    # with one friction force per step a direct reversal is first order; the
    # engine splits the step at the located zero of the slip rate (docs/engine.md)
    case = low_friction_case()
    exact = simulate(case.system, case.initial, case.load, t_end=6.0, dt=min(STEPS))
    assert sum(e.kind == "reversal" for e in exact.events) >= 5
    errs = _errors(case, 6.0, Release(case.initial.u, 0.02))
    p = order(errs, STEPS)
    print("low-friction case: errors", errs, "orders", p)
    assert 1.6 <= np.median(p) <= 2.6
    assert errs[STEPS.index(0.001)] <= 1e-5
