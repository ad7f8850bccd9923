"""Sensors: how a channel reads the motion it measures (gain, time lag, offset)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hbis.model import _validate as check

__all__ = ["SensorEffect"]


@dataclass(frozen=True)
class SensorEffect:
    """How one channel reads the motion: ``reading(t) = gain · x(t − lag_s) + offset``.

    Attributes
    ----------
    channel : str
        Channel name (a record channel, or ``u_b``/``v_b`` for the base displacement [m] and
        velocity [m/s]).
    gain : float
        Calibration factor [-].
    lag_s : float
        Time lag [s] (positive: the reading is late).
    offset : float
        Constant offset, in the channel's SI unit (m, m/s, m/s²).
    """

    channel: str
    gain: float = 1.0
    lag_s: float = 0.0
    offset: float = 0.0

    def __post_init__(self):
        name = type(self).__name__
        object.__setattr__(self, "gain", check.positive(name, "gain", self.gain))
        object.__setattr__(self, "lag_s", check.finite(name, "lag_s", self.lag_s))
        object.__setattr__(self, "offset", check.finite(name, "offset", self.offset))

    def apply(self, x: np.ndarray, dt: float) -> np.ndarray:
        """The reading of a sampled history ``x`` (last axis: time at step ``dt`` [s])."""
        x = np.asarray(x, dtype=float)
        if self.lag_s != 0.0:
            t = np.arange(x.shape[-1]) * dt
            x = np.apply_along_axis(lambda row: np.interp(t - self.lag_s, t, row), -1, x)
        return self.gain * x + self.offset

    def correct(self, reading: np.ndarray, dt: float) -> np.ndarray:
        """The motion a sampled ``reading`` of this channel measured: ``(reading(t + lag_s) −
        offset) / gain``, the inverse of :meth:`apply` (linear interpolation between samples; the
        last ``lag_s`` of a late reading hold its last sample)."""
        x = (np.asarray(reading, dtype=float) - self.offset) / self.gain
        if self.lag_s != 0.0:
            t = np.arange(x.shape[-1]) * dt
            x = np.apply_along_axis(lambda row: np.interp(t + self.lag_s, t, row), -1, x)
        return x
