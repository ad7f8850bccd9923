"""Response study of the Augusta model under ground motions.

References: the exact linear response (scipy lsim, first-order hold) of the building with
bearings that never yield and no friction; the convergence order of the trapezoidal MLF step;
the energy balance (Eq 4.37); agreement of every installed backend; hand-made histories for
the peak bookkeeping.
"""

from __future__ import annotations

import tomllib
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.signal import lsim

import hbis
from conftest import DATA, ROOT
from hbis.config import parse_config
from hbis.earthquake.response import run_record, run_study, summarise
from hbis.engine import available_backends
from hbis.errors import ConfigError
from hbis.io.ground_motion import GroundMotionRecord, read_ground_motion
from hbis.io.units import G

CONFIG = ROOT / "examples" / "augusta_test9.toml"
GM = DATA / "ground_motions"
# osqp's own notice about a future default, raised at every step of the osqp backend
pytestmark = pytest.mark.filterwarnings("ignore:The default value of raise_error:PendingDeprecationWarning")


@pytest.fixture(scope="module")
def config():
    return hbis.load_config(CONFIG)


@pytest.fixture(scope="module")
def elcentro_15s():
    record = read_ground_motion(GM / "RSN6_IMPVALL.I_I-ELC180-hor1.AT2")
    return GroundMotionRecord("elcentro_15s", record.dt, record.acc[:1501], record.source)


def _linear_config(Q_kN):
    """Augusta model without sliders and with bearings of strength Q_kN (1e7: never yields)."""
    with open(CONFIG, "rb") as fh:
        data = tomllib.load(fh)
    data["model"]["bearings"][0]["Q_kN"] = Q_kN
    del data["model"]["sliders"]
    return parse_config(data)


def _lsim_linear(cfg, k_base, record, dt, duration):
    """Exact response of M ü + C u̇ + K u = −M 1 ü_g (ü_g linear between samples)."""
    asm = cfg.building.assemble()
    M, C, K = asm.M, asm.C, asm.K.copy()
    K[0, 0] += k_base
    n = M.shape[0]
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ K, -Mi @ C]])
    B = np.concatenate([np.zeros(n), -np.ones(n)])[:, None]
    t = np.arange(int(round(duration / dt)) + 1) * dt
    ug = np.interp(t, record.time, record.acc, right=0.0)
    _, _, x = lsim((A, B, np.eye(2 * n), np.zeros((2 * n, 1))), ug, t, interp=True)
    u, v = x[:, :n], x[:, n:]
    return u, -(Mi @ (K @ u.T + C @ v.T)).T


def test_elastic_building_matches_exact_linear_response(elcentro_15s):
    """Bearings that never yield (k = 16·k0), no friction: the MLF run is a linear trapezoidal
    integration, second order.  Peaks within 1e-4 of the exact response at h = 1 ms
    (measured 3e-6 for u_b, ≤ 1.3e-5 for the accelerations), history error ratio ≈ 4 when h halves."""
    cfg = _linear_config(1e7)
    k_base = 16 * 2116.0
    errors = []
    for dt in (0.002, 0.001):
        u_ref, a_ref = _lsim_linear(cfg, k_base, elcentro_15s, dt, elcentro_15s.duration + 3.0)
        result = run_record(cfg, elcentro_15s, dt=dt, tail_s=3.0)
        errors.append(np.max(np.abs(result.u - u_ref)) / np.max(np.abs(u_ref)))
    summary = summarise(result, elcentro_15s, 1.0, cfg.story_heights_m, 0.15)
    assert summary.peak_base_displacement_m == pytest.approx(np.max(np.abs(u_ref[:, 0])), rel=1e-4)
    np.testing.assert_allclose(summary.peak_floor_acceleration_g, np.max(np.abs(a_ref), axis=0) / G, rtol=1e-4)
    drift_ref = np.max(np.abs(np.diff(u_ref, axis=1)) / np.array(cfg.story_heights_m), axis=0)
    np.testing.assert_allclose(summary.peak_drift, drift_ref, rtol=1e-4)
    assert 3.5 < errors[0] / errors[1] < 4.5


def test_energy_balance_closes_at_second_order(config, elcentro_15s):
    """Nonlinear model (yielding rubber, sliding friction), El Centro × 1.6: the balance error
    (Eq 4.37, built from the constitutive laws) is below 1e-5 at h = 1 ms and falls ≈ 4× per halving."""
    errs = [run_record(config, elcentro_15s, scale=1.6, dt=dt, tail_s=3.0).energy_balance_error
            for dt in (0.002, 0.001)]
    assert errs[1] < 1e-5
    assert 3.0 < errs[0] / errs[1] < 5.5


def test_every_backend_agrees_with_native(config, elcentro_15s):
    """Same record, every installed backend: histories within 1e-6 of the native exact solver
    (the engine accepts a backend answer with KKT residual ≤ 1e-6 of capacity)."""
    short = GroundMotionRecord("short", elcentro_15s.dt, elcentro_15s.acc[:401])
    ref = run_record(config, short, scale=1.6, solver="native", dt=0.005, tail_s=0.0)
    for name in available_backends():
        result = run_record(config, short, scale=1.6, solver=name, dt=0.005, tail_s=0.0)
        assert np.max(np.abs(result.u - ref.u)) <= 1e-6 * np.max(np.abs(ref.u)), name
        assert np.max(np.abs(result.a_abs - ref.a_abs)) <= 1e-6 * np.max(np.abs(ref.a_abs)), name


def test_summary_bookkeeping_on_hand_made_histories():
    """Two levels, three samples: every peak worked by hand."""
    u = np.array([[0.0, 0.0], [0.10, 0.1042], [-0.20, -0.2085]])
    a_abs = np.array([[0.0, 0.0], [1.0, -2.0], [0.5, 1.5]])
    result = SimpleNamespace(u=u, a_abs=a_abs, energy_balance_error=1e-7, solver="native")
    record = GroundMotionRecord("hand", 0.01, np.array([0.0, 0.1 * G, -0.2 * G]))
    s = summarise(result, record, 2.0, [4.25], 0.15)
    assert s.pga_g == pytest.approx(0.4, rel=1e-12)  # 2 × 0.2 g
    assert s.peak_base_displacement_m == pytest.approx(0.20)
    assert s.gamma_max == pytest.approx(0.20 / 0.15)  # 1.333
    assert s.residual_m == pytest.approx(-0.20)
    assert s.peak_floor_acceleration_g == pytest.approx((1.0 / G, 2.0 / G))
    assert s.peak_drift == pytest.approx((0.0085 / 4.25,))  # |−0.2085 + 0.20| / 4.25 = 0.002
    with pytest.raises(ConfigError, match="story heights"):
        summarise(result, record, 1.0, [4.25, 3.0], 0.15)


def test_study_mean_and_device_histories(config, elcentro_15s):
    records = [elcentro_15s, GroundMotionRecord("half", elcentro_15s.dt, 0.5 * elcentro_15s.acc)]
    study = run_study(config, records, scales=[1.0, 2.0], tail_s=2.0, code_demand_m=0.25, keep_histories=True)
    a, b = study.records
    # the same input twice (0.5·acc scaled by 2): identical demands, so the mean equals them
    assert b.peak_base_displacement_m == pytest.approx(a.peak_base_displacement_m, rel=1e-12)
    assert study.mean["peak_base_displacement_m"] == pytest.approx(a.peak_base_displacement_m, rel=1e-12)
    assert study.to_dict()["code_demand_m"] == 0.25
    hist = study.histories[0]
    # one bearing carries 1/16 of the lumped group; one 900 kN slider slides at μN = 0.0113·900 kN
    result = run_record(config, elcentro_15s, tail_s=2.0)
    np.testing.assert_allclose(hist.bearing_force, result.F_e[:, 0] / 16.0, rtol=1e-12)
    assert np.max(np.abs(hist.slider_force)) == pytest.approx(0.0113 * 900.0, rel=1e-9)
    assert hist.plastic.any() and not hist.plastic.all()
    sampled = np.interp(elcentro_15s.time, hist.time, hist.ground_acc)
    np.testing.assert_allclose(sampled, elcentro_15s.acc, rtol=0.0, atol=1e-9 * elcentro_15s.pga)


def test_a_bearing_carries_its_share_of_the_stiffening_springs(elcentro_15s):
    # sixteen stiffening springs beside the sixteen bearings: one bearing's force is 1/16 of the
    # rubber group plus one spring, k u_s sign(u) max(|u|/u_s - 1, 0)^n written out here
    with open(CONFIG, "rb") as fh:
        data = tomllib.load(fh)
    data["model"]["stiffening"] = [{"k_kN_per_m": 300.0, "u_s_m": 0.02, "exponent": 2.0, "count": 16}]
    cfg = parse_config(data)
    hist = run_study(cfg, [elcentro_15s], tail_s=2.0, keep_histories=True).histories[0]
    result = run_record(cfg, elcentro_15s, tail_s=2.0)
    u = result.u[:, 0]
    assert np.max(np.abs(u)) > 0.04  # the springs engage
    spring = 300.0 * 0.02 * np.sign(u) * np.maximum(np.abs(u) / 0.02 - 1.0, 0.0) ** 2
    np.testing.assert_allclose(hist.bearing_force, result.F_e[:, 0] / 16.0 + spring, rtol=1e-12, atol=1e-9)
