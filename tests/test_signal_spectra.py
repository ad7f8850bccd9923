"""Fourier amplitude spectra, peak picking and logarithmic decrement against analytic signals."""

from __future__ import annotations

import numpy as np
import pytest

from hbis.errors import RecordError
from hbis.signal import fourier_amplitude, log_decrement, lowcut_fir, spectral_peaks

DT = 1e-3


def test_spectrum_amplitude_and_peaks_of_two_sines():
    t = np.arange(0, 20, DT)
    x = 1.0 * np.sin(2 * np.pi * 0.5 * t) + 0.3 * np.sin(2 * np.pi * 6.5 * t)
    f, a = fourier_amplitude(x, DT)
    # a sine of amplitude A over duration T has |X(f0)| = A T / 2
    assert a[np.argmin(abs(f - 0.5))] == pytest.approx(1.0 * 20 / 2, rel=1e-3)
    np.testing.assert_allclose(spectral_peaks(f, a, n=2), [0.5, 6.5], atol=0.05)


def test_log_decrement_recovers_damping_and_period():
    zeta, fn = 0.20, 0.55
    wd = 2 * np.pi * fn * np.sqrt(1 - zeta**2)
    t = np.arange(0, 8, DT)
    u = np.exp(-zeta * 2 * np.pi * fn * t) * np.cos(wd * t)
    res = log_decrement(u, DT)
    assert res.zeta_exact == pytest.approx(zeta, abs=1e-3)  # Eq 1.1c is exact for viscous decay
    assert res.zeta_approx == pytest.approx(res.delta / (2 * np.pi))
    assert res.period_s == pytest.approx(2 * np.pi / wd, abs=2 * DT)
    with pytest.raises(RecordError):
        log_decrement(np.linspace(0, 1, 100), DT)


def test_lowcut_fir_is_zero_phase_and_cuts_low_frequencies():
    t = np.arange(0, 60, DT)
    slow = np.sin(2 * np.pi * 0.05 * t)
    fast = np.sin(2 * np.pi * 2.0 * t)
    y = lowcut_fir(slow + fast, DT, 0.3)
    mid = slice(20_000, 40_000)  # away from the edges
    assert np.max(np.abs(y[mid] - fast[mid])) < 0.02  # passes 2 Hz unshifted, stops 0.05 Hz
