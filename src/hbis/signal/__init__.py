"""Signal processing of release-test records (thesis Ch 2): windows, baseline fitting,
relative response, filters, spectra, and the exact response of linear SDOF oscillators
(``sdof``: the recurrence of the response spectra and of the stage-2 identification).
Pure functions on arrays; never imports the engine.

The names below are imported when first read (they need scipy.signal and scipy.integrate;
``sdof`` needs numba), so importing the package loads none of these.
"""

from __future__ import annotations

from hbis._lazy import exports

#: Public name -> the module that defines it (imported when the name is first read).
_LAZY = {
    "EndConditions": "hbis.signal.baseline",
    "baseline_fit": "hbis.signal.baseline",
    "end_conditions": "hbis.signal.baseline",
    "integrate": "hbis.signal.baseline",
    "AUGUSTA_STORY_HEIGHTS_M": "hbis.signal.process",
    "ProcessedTest": "hbis.signal.process",
    "ProcessOptions": "hbis.signal.process",
    "process_test": "hbis.signal.process",
    "drifts": "hbis.signal.response",
    "e2_percent": "hbis.signal.response",
    "filtered_refit": "hbis.signal.response",
    "lowcut_fir": "hbis.signal.response",
    "peak_abs": "hbis.signal.response",
    "relative_to_base": "hbis.signal.response",
    "LogDecrement": "hbis.signal.spectra",
    "fourier_amplitude": "hbis.signal.spectra",
    "log_decrement": "hbis.signal.spectra",
    "spectral_peaks": "hbis.signal.spectra",
    "check_signal": "hbis.signal.sdof",
    "foh_matrices": "hbis.signal.sdof",
    "sdof_histories": "hbis.signal.sdof",
    "modal_squared_errors": "hbis.signal.sdof",
    "sdof_peaks": "hbis.signal.sdof",
    "StrongMotionWindow": "hbis.signal.window",
    "csa_normalised": "hbis.signal.window",
    "csa_rate": "hbis.signal.window",
    "detect_end": "hbis.signal.window",
    "detect_onset": "hbis.signal.window",
    "moving_mean": "hbis.signal.window",
    "noise_sigma": "hbis.signal.window",
}

__all__ = [
    "AUGUSTA_STORY_HEIGHTS_M",
    "baseline_fit",
    "check_signal",
    "csa_normalised",
    "csa_rate",
    "detect_end",
    "detect_onset",
    "drifts",
    "e2_percent",
    "end_conditions",
    "filtered_refit",
    "foh_matrices",
    "fourier_amplitude",
    "integrate",
    "log_decrement",
    "lowcut_fir",
    "modal_squared_errors",
    "moving_mean",
    "noise_sigma",
    "peak_abs",
    "process_test",
    "relative_to_base",
    "sdof_histories",
    "sdof_peaks",
    "spectral_peaks",
    "EndConditions",
    "LogDecrement",
    "ProcessOptions",
    "ProcessedTest",
    "StrongMotionWindow",
]

__getattr__, __dir__ = exports(__name__, _LAZY)
