"""Response spectra against independent references.

References: scipy.signal.lsim with first-order hold (matrix exponential of the augmented
state-space system, exact for linearly interpolated input); the closed-form step response;
the textbook values of Chopra for El Centro N-S.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lsim

from conftest import DATA
from hbis.earthquake.spectra import response_spectrum, sdof_response
from hbis.errors import ModelError, RecordError
from hbis.io.ground_motion import read_ground_motion

GM = DATA / "ground_motions"
RTOL = 1e-6  # target: exact to 1e-6 relative


def _lsim_sdof(acc, dt, period, zeta):
    """(u, v) at the samples from scipy's exact first-order-hold simulation."""
    w = 2.0 * np.pi / period
    A = np.array([[0.0, 1.0], [-w * w, -2.0 * zeta * w]])
    B = np.array([[0.0], [-1.0]])
    t = np.arange(acc.size) * dt
    _, _, x = lsim((A, B, np.eye(2), np.zeros((2, 1))), acc, t, interp=True)
    return A, B, x


def _lsim_peaks(acc, dt, period, zeta):
    """Peaks of |u|, |v|, |ü_abs| over the record and its free vibration (lsim on a fine tail).

    The tail: one step ramping to zero (as the spectrum assumes), then 1.5 natural periods of
    free vibration sampled at T/4000 (sampling error of the tail peak < 1e-6).
    """
    w = 2.0 * np.pi / period
    A, B, x = _lsim_sdof(np.append(acc, 0.0), dt, period, zeta)
    n_tail = 6000
    t_tail = np.arange(n_tail) * (1.5 * period / n_tail)
    _, _, x_tail = lsim((A, B, np.eye(2), np.zeros((2, 1))), np.zeros(n_tail), t_tail, X0=x[-1], interp=True)
    states = np.vstack([x, x_tail])
    a_abs = -(w * w) * states[:, 0] - 2.0 * zeta * w * states[:, 1]
    u_peak_index = int(np.argmax(np.abs(states[:, 0])))
    return np.max(np.abs(states), axis=0), np.max(np.abs(a_abs)), u_peak_index >= x.shape[0]


@pytest.fixture(scope="module")
def elcentro():
    return read_ground_motion(GM / "RSN6_IMPVALL.I_I-ELC180-hor1.AT2")


@pytest.mark.parametrize("zeta", [0.0, 0.02, 0.05, 0.2])
@pytest.mark.parametrize("period", [0.05, 0.3, 1.0, 2.44, 10.0])
def test_histories_match_lsim(elcentro, period, zeta):
    u, v = sdof_response(elcentro.acc, elcentro.dt, period, zeta)
    _, _, x = _lsim_sdof(elcentro.acc, elcentro.dt, period, zeta)
    assert np.max(np.abs(u - x[:, 0])) <= RTOL * np.max(np.abs(x[:, 0]))
    assert np.max(np.abs(v - x[:, 1])) <= RTOL * np.max(np.abs(x[:, 1]))


@pytest.mark.parametrize("period", [0.1, 0.5, 2.0, 4.5, 8.0])
def test_spectrum_peaks_match_lsim(elcentro, period):
    zeta = 0.05
    (u_ref, v_ref), a_ref, _ = _lsim_peaks(elcentro.acc, elcentro.dt, period, zeta)
    spec = response_spectrum(elcentro.acc, elcentro.dt, [period], zeta)
    assert spec.sd[0] == pytest.approx(u_ref, rel=RTOL)
    assert spec.sv[0] == pytest.approx(v_ref, rel=RTOL)
    assert spec.sa[0] == pytest.approx(a_ref, rel=RTOL)
    w = 2.0 * np.pi / period
    assert spec.psa[0] == pytest.approx(w * w * u_ref, rel=RTOL)
    assert spec.psv[0] == pytest.approx(w * u_ref, rel=RTOL)


@pytest.mark.parametrize("period, zeta", [(6.0, 0.05), (3.0, 0.0), (4.5, 0.187)])
def test_peak_after_the_record_is_found(elcentro, period, zeta):
    """A truncated record whose largest response is free vibration after it (no zero padding)."""
    acc = elcentro.acc[:300]  # first 3 s
    (u_ref, v_ref), a_ref, peak_in_tail = _lsim_peaks(acc, elcentro.dt, period, zeta)
    assert peak_in_tail, "test case must exercise the free-vibration tail"
    spec = response_spectrum(acc, elcentro.dt, [period], zeta)
    assert spec.sd[0] == pytest.approx(u_ref, rel=RTOL)
    assert spec.sv[0] == pytest.approx(v_ref, rel=RTOL)
    assert spec.sa[0] == pytest.approx(a_ref, rel=RTOL)


def test_odd_time_step_record():
    """Sturno, dt = 0.0024 s, at the isolation period of the thesis (2.44 s, 18.7 %)."""
    record = read_ground_motion(GM / "RSN292_ITALY_A-STU_313.AT2")
    (u_ref, v_ref), a_ref, _ = _lsim_peaks(record.acc, record.dt, 2.44, 0.187)
    spec = response_spectrum(record.acc, record.dt, [2.44], 0.187)
    assert spec.sd[0] == pytest.approx(u_ref, rel=RTOL)
    assert spec.sa[0] == pytest.approx(a_ref, rel=RTOL)


@pytest.mark.parametrize("zeta", [0.0, 0.05, 0.3])
def test_suddenly_applied_ground_acceleration(zeta):
    """Constant ü_g = a0 from t = 0 (a step at rest): u(t) = −a0/ω²[1 − e^{−ζωt}(cos ω_D t + ζ/√(1−ζ²) sin ω_D t)].

    Peak |u| = a0/ω² (1 + exp(−ζπ/√(1−ζ²))) at t = π/ω_D, which is a sample here.
    """
    period, a0 = 1.3, 2.0
    w = 2.0 * np.pi / period
    wd = w * np.sqrt(1.0 - zeta**2)
    dt = (np.pi / wd) / 200.0
    t = np.arange(2001) * dt
    u_exact = -a0 / w**2 * (1.0 - np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t)))
    u, _ = sdof_response(np.full(t.size, a0), dt, period, zeta)
    np.testing.assert_allclose(u, u_exact, rtol=0.0, atol=1e-12 * a0 / w**2)
    if zeta > 0.0:  # the first overshoot is the largest excursion, also after the record ends
        peak = a0 / w**2 * (1.0 + np.exp(-zeta * np.pi / np.sqrt(1.0 - zeta**2)))
        spec = response_spectrum(np.full(t.size, a0), dt, [period], zeta)
        assert spec.sd[0] == pytest.approx(peak, rel=1e-12)


def test_chopra_textbook_values():
    """Chopra, Dynamics of Structures, Fig 6.4.1: D = 2.67 / 5.97 / 7.47 in at Tn = 0.5 / 1 / 2 s, ζ = 2 %.

    Compared within their rounding (±0.005 in).  The 1559 values of Chopra's table are used as
    the series starting at t = 0 (as in OpenSees' elCentro.AT2, see PROVENANCE.md); with the
    CSV's extra leading zero the values are 2.6739 / 5.9662 / 7.46497 in, the last 0.00003 in
    outside the rounding of 7.47 — the leading zero delays the whole record by one step.
    """
    record = read_ground_motion(GM / "elcentro_ns_chopra.csv")
    assert record.acc[0] == 0.0
    spec = response_spectrum(record.acc[1:], record.dt, [0.5, 1.0, 2.0], 0.02)
    np.testing.assert_allclose(spec.sd / 0.0254, [2.67, 5.97, 7.47], rtol=0.0, atol=0.005)


def test_rigid_oscillator_and_vectorised_periods(elcentro):
    periods = np.array([0.0, 0.2, 1.0])
    spec = response_spectrum(elcentro.acc, elcentro.dt, periods, 0.05)
    assert spec.sd[0] == 0.0 and spec.psa[0] == spec.sa[0] == pytest.approx(elcentro.pga, rel=1e-15)
    one = response_spectrum(elcentro.acc, elcentro.dt, [1.0], 0.05)
    assert spec.sd[2] == one.sd[0]


@pytest.mark.parametrize(
    "kwargs, error",
    [
        ({"zeta": 1.0}, ModelError),
        ({"zeta": -0.01}, ModelError),
        ({"periods": [-1.0]}, ModelError),
        ({"acc": np.array([0.0, np.nan, 1.0])}, RecordError),
        ({"dt": 0.0}, RecordError),
    ],
)
def test_invalid_input(kwargs, error):
    args = {"acc": np.array([0.0, 1.0, 0.0]), "dt": 0.01, "periods": [1.0], "zeta": 0.05} | kwargs
    with pytest.raises(error):
        response_spectrum(**args)
