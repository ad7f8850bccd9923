"""Residual tools against cases with a known answer."""

import numpy as np
import pytest

from hbis.loop.diagnose import effective_samples, information_criteria
from hbis.loop.residuals import (
    aux_correlation,
    binned_residual,
    residual_spectrum,
    reversal_state,
)

DT = 1e-3


def test_reversal_state_of_a_sine():
    t = np.arange(0, 4, DT)
    u = 0.01 * np.sin(2 * np.pi * t)  # extremes at t = 0.25 + k/2
    s = reversal_state(u, DT)
    last_ext = np.where(t < 0.25, 0.0, 0.25 + np.floor((t - 0.25) / 0.5) * 0.5)
    ok = np.abs(((t - 0.25) % 0.5)) > 0.01  # away from the extremes (the tolerance delays the switch)
    np.testing.assert_allclose(s.time_since[ok], (t - last_ext)[ok], atol=1.5 * DT)
    u_ext = np.where(t < 0.25, 0.0, 0.01 * np.sin(2 * np.pi * last_ext))
    np.testing.assert_allclose(s.distance_since[ok], np.abs(u - u_ext)[ok], atol=1e-6)
    np.testing.assert_array_equal(s.direction[ok], np.sign(np.cos(2 * np.pi * t))[ok])


def test_reversal_tolerance_ignores_quantisation_noise():
    t = np.arange(0, 2, DT)
    rng = np.random.default_rng(0)
    u = np.round((0.01 * np.sin(np.pi * t) + 2e-6 * rng.normal(size=t.size)) / 1.5e-6) * 1.5e-6
    s = reversal_state(u, DT)
    switches = np.flatnonzero(np.diff(s.direction)) + 1
    assert switches.size == 2  # the two true reversals, at t = 0.5 and 1.5 s
    np.testing.assert_allclose(t[switches], [0.5, 1.5], atol=0.02)


def test_binned_residual_explains_a_function_of_the_state_and_not_noise():
    rng = np.random.default_rng(1)
    x = rng.uniform(0, 1, 20000)
    b = binned_residual("x", x, np.exp(-x / 0.2) + 0.01 * rng.normal(size=x.size), n_bins=40)
    assert b.explained > 0.98
    assert binned_residual("x", x, rng.normal(size=x.size)).explained < 0.01


def test_aux_correlation_is_pearson():
    rng = np.random.default_rng(2)
    a = rng.normal(size=5000)
    r = 0.6 * a + 0.8 * rng.normal(size=a.size)
    rho = aux_correlation(r, {"a": a, "b": rng.normal(size=a.size)})
    assert rho["a"] == pytest.approx(np.corrcoef(a, r)[0, 1], abs=1e-12)
    assert abs(rho["b"]) < 0.05


def test_effective_samples_and_bic():
    rng = np.random.default_rng(4)
    white = rng.normal(size=20000)
    assert effective_samples(white) > 5000
    smooth = np.convolve(white, np.ones(100) / 100, mode="same")  # correlated over ~100 samples
    assert 100 < effective_samples(smooth) < 400
    aic, bic = information_criteria(sse=10.0, n=1000, k=2, n_eff=100.0)
    assert aic == pytest.approx(100 * np.log(0.01) + 4)
    assert bic == pytest.approx(100 * np.log(0.01) + 2 * np.log(100))


def test_residual_spectrum_peaks_at_a_missing_mode_and_keeps_its_power():
    t = np.arange(0, 40, DT)
    r = 0.3 * np.sin(2 * np.pi * 7.0 * t) + 0.01 * np.random.default_rng(5).normal(size=t.size)
    f, psd = residual_spectrum(r, DT)
    assert f[np.argmax(psd)] == pytest.approx(7.0, abs=0.25)  # 4-s segments: 0.25 Hz bins
    assert np.sum(psd) * (f[1] - f[0]) == pytest.approx(np.var(r), rel=0.05)  # Parseval


def test_pointer_names_fast_force_collapses_and_the_noise_floor():
    """A sliding record whose measured force drops to zero for 15 ms at four instants (the stroke
    keeps its direction): the residual of the slider model is those pulses plus white noise, so
    the pointer must count four collapses, put nearly all the excess energy in them, and measure
    the noise it was given."""
    from hbis.loop.device_models import coulomb_force
    from hbis.loop.device_pointer import pointer

    dt = 1 / 1024
    t = np.arange(0, 8, dt)
    u = 0.02 * np.sin(2 * np.pi * 0.25 * t)
    model = coulomb_force(u, 10.0, 12.0)[0]
    rng = np.random.default_rng(1)
    force = model + 0.05 * rng.normal(size=t.size)
    for t0 in (0.5, 1.2, 2.6, 5.3):  # inside sliding phases (reversals at 1, 3, 5, 7 s)
        k = int(t0 / dt)
        force[k:k + 15] = 0.05 * rng.normal(size=15)
    p = pointer([("r", u, dt, force, model)], (10.0, 12.0), training=[])
    (rec,) = p.records
    assert rec.collapses == 4
    assert rec.phase_share["fast force collapse"] > 0.95
    assert np.sqrt(rec.noise_ms) == pytest.approx(0.05, rel=0.1)
    assert any("4 fast force collapses" in line and "seen in no training record" in line for line in p.text)


def test_pointer_flags_strokes_shorter_than_any_training_stroke():
    """Training: a 20-mm sine. Held out: the same sine, then 0.5-mm wiggles, the model wrong on the
    wiggles only (measured force there 1 kN above it): all the excess energy must be flagged as
    lying on strokes shorter than any training stroke, and the shortest stroke measured."""
    from hbis.loop.device_models import coulomb_force
    from hbis.loop.device_pointer import pointer

    dt = 1 / 1024
    t = np.arange(0, 8, dt)
    big = 0.02 * np.sin(2 * np.pi * 0.25 * t)
    small = 0.00025 * np.sin(2 * np.pi * 2.0 * t)  # strokes of 0.5 mm between reversals
    u = np.concatenate([big, small])
    model = coulomb_force(u, 10.0, 12.0)[0]
    rng = np.random.default_rng(2)
    force = model + 0.02 * rng.normal(size=u.size)
    force[t.size:] += 1.0
    train_force = coulomb_force(big, 10.0, 12.0)[0] + 0.02 * rng.normal(size=t.size)
    p = pointer([("train", big, dt, train_force, coulomb_force(big, 10.0, 12.0)[0]), ("held", u, dt, force, model)],
                (10.0, 12.0), training=["train"])
    held = p.records[1]
    assert held.short_share > 0.97
    assert held.short_time == pytest.approx(0.5, abs=0.02)
    assert held.min_stroke_m == pytest.approx(0.0005, rel=0.05)
    assert any("shorter than any training record holds" in line for line in p.text)
