"""Unit conversion at the edges of hbis.

hbis works in SI internally with structural units: kN, m, s, t (tonne), so that
accelerations are m/s², forces kN and masses t (kN = t·m/s²).  Records name their
units in a sidecar; this module converts them to the internal ones.
"""

from __future__ import annotations

import numpy as np

from hbis.errors import RecordError

__all__ = ["G", "UNITS", "to_si", "quantity_of_unit"]

#: Standard gravity (m/s²).
G = 9.80665

#: unit name -> (quantity, factor to the internal unit)
UNITS: dict[str, tuple[str, float]] = {
    "g": ("acceleration", G),
    "m/s2": ("acceleration", 1.0),
    "cm/s2": ("acceleration", 0.01),
    "in/s2": ("acceleration", 0.0254),
    "m/s": ("velocity", 1.0),
    "cm/s": ("velocity", 0.01),
    "in/s": ("velocity", 0.0254),
    "m": ("displacement", 1.0),
    "cm": ("displacement", 0.01),
    "mm": ("displacement", 0.001),
    "in": ("displacement", 0.0254),
    "kN": ("force", 1.0),
    "N": ("force", 1e-3),
    "kip": ("force", 4.4482216152605),
    "lb": ("force", 4.4482216152605e-3),
}


def quantity_of_unit(unit: str) -> str:
    """Return the physical quantity a unit measures ('acceleration', 'force', ...).

    Raises
    ------
    RecordError
        If the unit is unknown; the message lists the known ones.
    """
    try:
        return UNITS[unit][0]
    except KeyError:
        raise RecordError(
            f"unknown unit {unit!r}; known units: {', '.join(UNITS)}"
        ) from None


def to_si(values, unit: str) -> np.ndarray:
    """Convert ``values`` given in ``unit`` to the internal unit of its quantity.

    Parameters
    ----------
    values : array_like
        Samples in ``unit``.
    unit : str
        One of :data:`UNITS`.

    Returns
    -------
    numpy.ndarray
        Samples in m/s², m/s, m or kN.
    """
    quantity_of_unit(unit)
    return np.asarray(values, dtype=float) * UNITS[unit][1]
