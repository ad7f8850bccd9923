"""Signal processing of release-test records (thesis Ch 2): windows, baseline fitting,
relative response, filters, spectra.  Pure functions on arrays; never imports the engine."""

from hbis.signal.baseline import EndConditions, baseline_fit, end_conditions, integrate
from hbis.signal.process import AUGUSTA_STORY_HEIGHTS_M, ProcessedTest, ProcessOptions, process_test
from hbis.signal.response import (
    drifts,
    e2_percent,
    filtered_refit,
    lowcut_fir,
    peak_abs,
    relative_to_base,
)
from hbis.signal.spectra import LogDecrement, fourier_amplitude, log_decrement, spectral_peaks
from hbis.signal.window import (
    StrongMotionWindow,
    csa_normalised,
    csa_rate,
    detect_end,
    detect_onset,
    moving_mean,
    noise_sigma,
)

__all__ = [
    "AUGUSTA_STORY_HEIGHTS_M",
    "EndConditions",
    "LogDecrement",
    "ProcessOptions",
    "ProcessedTest",
    "StrongMotionWindow",
    "baseline_fit",
    "csa_normalised",
    "csa_rate",
    "detect_end",
    "detect_onset",
    "drifts",
    "e2_percent",
    "end_conditions",
    "filtered_refit",
    "fourier_amplitude",
    "integrate",
    "log_decrement",
    "lowcut_fir",
    "moving_mean",
    "noise_sigma",
    "peak_abs",
    "process_test",
    "relative_to_base",
    "spectral_peaks",
]
