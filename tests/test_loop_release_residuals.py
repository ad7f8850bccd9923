"""Release-test residuals against independent references: the engine's own device forces,
analytic spectra and errors."""

import numpy as np
import pytest

from hbis.engine import Release, simulate_model
from hbis.identify.datasets import IsolationData
from hbis.model import BilinearBearing, Building, CoulombSliders, Superstructure, ViscousDamper
from hbis.loop.release.residuals import (
    V_STOP,
    channel_residuals,
    isolation_force_residual,
    nrmse_pct,
    residual_spectrum,
    residual_vs_state,
    rubber_force,
    state_features,
    time_since_stop,
)

U0 = 0.1


def _building():
    ss = Superstructure.from_modal([733.3, 589.5, 279.6], [4.1, 12.8, 19.9], [0.035, 0.07, 0.028],
                                   [[0.452, -0.713, 0.638], [0.812, -0.09, -1.026], [1.0, 1.0, 1.0]])
    return Building(797.5, ss, bearings=(BilinearBearing(2116.0, 600.0, 40.2, count=16),),
                    sliders=(CoulombSliders(157.0, 1.0),), dampers=(ViscousDamper(60.0),))


def test_rubber_force_equals_the_engine_bearing_force_along_its_motion():
    b = _building()
    res = simulate_model(b, Release(U0), 0.001, 3.0)
    F = rubber_force(b, res.u[:, 0], U0)
    assert np.max(np.abs(F - res.F_e[:, 0])) <= 1e-6 * np.max(np.abs(res.F_e))


def test_force_residual_vanishes_on_the_model_own_response():
    b = _building()
    res = simulate_model(b, Release(U0), 0.001, 3.0)
    k = 3  # start after the ramp: the push load is not an isolation force
    data = IsolationData("sim", 0.001, res.u[k:].T, res.v[k:].T, res.a_abs[k:].T, U0, None, ("a", "b", "c", "d"))
    r = isolation_force_residual(data, b)
    peak = np.max(np.abs(r.measured))
    moving = r.moving[1:-1]
    # the friction of a sample in motion is the capacity; within one step of a reversal the step-mean
    # friction differs (docs/engine.md), so the median is compared and the 99th percentile bounded
    assert np.median(np.abs(r.residual[1:-1][moving])) <= 1e-6 * peak
    assert np.quantile(np.abs(r.residual[1:-1]), 0.99) <= 1e-3 * peak


def test_nrmse_and_channel_residuals():
    t = np.linspace(0, 1, 1001)
    m = np.sin(2 * np.pi * 3 * t)
    assert nrmse_pct(m, 1.1 * m) == pytest.approx(10.0, rel=1e-12)
    r = channel_residuals({"x": m, "y": m}, {"x": 1.1 * m, "y": 0.8 * m})
    assert r.nrmse["y"] == pytest.approx(20.0, rel=1e-12)
    assert r.mean == pytest.approx(15.0, rel=1e-12)
    np.testing.assert_allclose(r.residual["x"], 0.1 * m)


def test_spectrum_peak_and_amplitude_of_a_sine():
    dt = 0.001
    t = np.arange(4000) * dt
    f, a = residual_spectrum(0.7 * np.sin(2 * np.pi * 12.5 * t), dt)
    k = int(np.argmax(a))
    assert f[k] == pytest.approx(12.5, abs=0.25)
    assert a[k] == pytest.approx(0.7, rel=0.02)


def test_time_since_stop_and_state_bins():
    dt = 0.01
    v = np.concatenate([np.zeros(5), np.full(10, 0.1), np.full(10, -0.1)])
    ts = time_since_stop(v, dt)
    assert ts[4] == 0 and ts[14] == pytest.approx(9 * dt) and ts[15] == 0 and ts[24] == pytest.approx(9 * dt)
    u = np.cumsum(v) * dt
    prof = residual_vs_state(2.0 * v, u, v, dt, n_bins=4)
    centres, mean, count = prof.bins["v"]
    assert count.sum() == v.size
    np.testing.assert_allclose(mean[centres > 0.05], 0.2)
    assert V_STOP < 0.1


def test_state_features_unit_rms_and_names():
    t = np.linspace(0, 3, 3000)
    u = 0.1 * np.cos(2 * np.pi * 0.6 * t)
    v = np.gradient(u, t)
    names, X = state_features(u, v, t[1] - t[0])
    assert X.shape == (t.size, len(names))
    np.testing.assert_allclose(np.sqrt(np.mean(X**2, axis=0)), 1.0, rtol=1e-12)
