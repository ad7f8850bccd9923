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
        return self.gain * _read_at(x, dt, -self.lag_s) + self.offset

    def correct(self, reading: np.ndarray, dt: float) -> np.ndarray:
        """The motion a sampled ``reading`` of this channel measured: ``(reading(t + lag_s) −
        offset) / gain``, the inverse of :meth:`apply` (linear interpolation between samples; the
        last ``lag_s`` of a late reading hold its last sample)."""
        return _read_at((np.asarray(reading, dtype=float) - self.offset) / self.gain, dt, self.lag_s)


def _read_at(x, dt: float, shift_s: float) -> np.ndarray:
    """``x`` (last axis: time at step ``dt`` [s]) read ``shift_s`` [s] later at every sample, by
    linear interpolation; beyond the ends the end samples hold."""
    x = np.asarray(x, dtype=float)
    if shift_s == 0.0:
        return x
    t = np.arange(x.shape[-1]) * dt
    return np.apply_along_axis(lambda row: np.interp(t + shift_s, t, row), -1, x)
