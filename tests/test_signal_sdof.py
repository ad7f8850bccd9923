"""The exact SDOF recurrence of hbis.signal.sdof: against scipy's first-order-hold lsim, batched
against one-at-a-time, peaks against histories, modal squared errors against lsim superposed,
one input check for spectra and stage 2."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy.signal import lsim

from hbis.earthquake.spectra import response_spectrum, sdof_response
from hbis.errors import RecordError
from hbis.identify.stage2 import modal_superstructure, relative_response
from hbis.signal.sdof import check_signal, modal_squared_errors, sdof_histories, sdof_peaks

DT = 0.01


@pytest.fixture(scope="module")
def acc():
    """A band-limited random ground acceleration, 20 s at 100 Hz (m/s²)."""
    rng = np.random.default_rng(7)
    white = rng.standard_normal(2001)
    return np.convolve(white, np.hanning(15) / 7.5, mode="same")


def _lsim(acc, dt, omega, zeta):
    A = np.array([[0.0, 1.0], [-omega * omega, -2.0 * zeta * omega]])
    t = np.arange(acc.size) * dt
    _, _, x = lsim((A, np.array([[0.0], [-1.0]]), np.eye(2), np.zeros((2, 1))), acc, t, interp=True)
    return x


def test_histories_match_lsim_and_do_not_depend_on_the_batch(acc):
    omega = 2 * np.pi / np.array([[0.05, 0.3, 1.0], [2.44, 5.0, 10.0]])
    zeta = np.array([[0.0, 0.02, 0.05], [0.187, 0.3, 0.05]])
    u, v, a = sdof_histories(omega, zeta, acc, DT)
    assert u.shape == v.shape == a.shape == (2, 3, acc.size)
    for i, j in np.ndindex(omega.shape):
        x = _lsim(acc, DT, omega[i, j], zeta[i, j])
        assert np.max(np.abs(u[i, j] - x[:, 0])) <= 1e-9 * np.max(np.abs(x[:, 0]))
        assert np.max(np.abs(v[i, j] - x[:, 1])) <= 1e-9 * np.max(np.abs(x[:, 1]))
        one = sdof_histories(omega[i, j:j + 1], zeta[i, j:j + 1], acc, DT)
        np.testing.assert_array_equal(one[0][0], u[i, j])  # each series is its own loop
    # the equation of motion holds at the samples: ü = −ü_g − 2ζω u̇ − ω² u
    np.testing.assert_allclose(a, -acc - 2 * (zeta * omega)[..., None] * v - (omega**2)[..., None] * u)


def test_modal_squared_errors_against_lsim_superposed(acc):
    """Channels of three candidates (two channels, three oscillators each), built from lsim's
    histories and summed here, against the fused kernel; a candidate's errors do not depend on
    the others in its batch."""
    rng = np.random.default_rng(3)
    omega = 2 * np.pi / rng.uniform(0.05, 2.0, (3, 3))
    zeta = rng.uniform(0.0, 0.2, (3, 3))
    W = rng.normal(size=(3, 2, 3))
    v_meas, a_meas = rng.normal(scale=0.05, size=(2, acc.size)), rng.normal(scale=0.5, size=(2, acc.size))
    sse_v, sse_a = modal_squared_errors(omega, zeta, W, acc, DT, v_meas, a_meas)
    for b in range(3):
        x = [_lsim(acc, DT, omega[b, n], zeta[b, n]) for n in range(3)]
        qd = np.array([xn[:, 1] for xn in x])
        qdd = np.array([-acc - 2 * zeta[b, n] * omega[b, n] * xn[:, 1] - omega[b, n] ** 2 * xn[:, 0]
                        for n, xn in enumerate(x)])
        assert sse_v[b] == pytest.approx(np.sum((W[b] @ qd - v_meas) ** 2), rel=1e-9)
        assert sse_a[b] == pytest.approx(np.sum((W[b] @ qdd - a_meas) ** 2), rel=1e-9)
        one = modal_squared_errors(omega[b:b + 1], zeta[b:b + 1], W[b:b + 1], acc, DT, v_meas, a_meas)
        assert one[0][0] == pytest.approx(sse_v[b], rel=1e-14) and one[1][0] == pytest.approx(sse_a[b], rel=1e-14)


def test_peaks_are_the_peaks_of_the_histories(acc):
    omega = 2 * np.pi / np.geomspace(0.05, 10.0, 17)
    zeta = 0.05
    sd, sv, sa = sdof_peaks(omega, zeta, acc, DT, free_vibration=False)
    u, v, a = sdof_histories(omega, np.full(omega.shape, zeta), acc, DT)
    # the same recurrence, so the same numbers; the absolute acceleration is formed differently
    np.testing.assert_array_equal(sd, np.max(np.abs(u), axis=-1))
    np.testing.assert_array_equal(sv, np.max(np.abs(v), axis=-1))
    np.testing.assert_allclose(sa, np.max(np.abs(a + acc), axis=-1), rtol=1e-12)


def test_free_vibration_peak_against_a_dense_sampling():
    """Record ends while the oscillator moves: the peak is in the free vibration afterwards."""
    dt, period, zeta = 0.01, 4.0, 0.05
    acc = np.full(101, 1.0)  # 1 s of constant acceleration, then a ramp to zero over one step
    sd, sv, sa = sdof_peaks([2 * np.pi / period], zeta, acc, dt)
    # reference: the same input on a grid 100 times finer, over 3 periods after the record
    fine = 0.0001
    t = np.arange(0.0, 1.01 + 3 * period, fine)
    acc_fine = np.interp(t, [0.0, 1.0, 1.01, t[-1]], [1.0, 1.0, 0.0, 0.0])
    w = 2 * np.pi / period
    x = _lsim(acc_fine, fine, w, zeta)
    a_abs = -w * w * x[:, 0] - 2 * zeta * w * x[:, 1]
    assert np.argmax(np.abs(x[:, 0])) > 1.01 / fine
    assert sd[0] == pytest.approx(np.max(np.abs(x[:, 0])), rel=1e-6)
    assert sv[0] == pytest.approx(np.max(np.abs(x[:, 1])), rel=1e-6)
    assert sa[0] == pytest.approx(np.max(np.abs(a_abs)), rel=1e-6)


@pytest.mark.parametrize(
    "acc, dt",
    [
        (np.array([0.0, np.nan, 1.0]), DT),
        (np.array([0.0, np.inf, 1.0]), DT),
        (np.array([1.0]), DT),
        (np.zeros((2, 3)), DT),
        (np.zeros(3), 0.0),
        (np.zeros(3), -0.01),
        (np.zeros(3), float("nan")),
        (np.zeros(3), "0.01"),
    ],
)
def test_one_error_for_a_bad_signal(acc, dt):
    """The same bad input raises RecordError from the check, the spectra and stage 2."""
    with pytest.raises(RecordError):
        check_signal(acc, dt)
    with pytest.raises(RecordError):
        response_spectrum(acc, dt, [1.0])
    with pytest.raises(RecordError):
        sdof_response(acc, dt, 1.0)
    model = modal_superstructure([600.0, 500.0], [0.25, 0.08], [0.03, 0.05], [0.5, 1.0])
    with pytest.raises(RecordError):
        relative_response(model, acc, dt)


def test_the_signal_layer_imports_neither_the_engine_nor_numba_until_asked():
    code = (
        "import sys, hbis.signal; print('numba' in sys.modules); "
        "import hbis.signal.sdof; print(sorted(m for m in sys.modules if m.startswith('hbis.engine')))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split("\n")[:2] == ["False", "[]"]
