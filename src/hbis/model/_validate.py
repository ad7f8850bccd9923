"""Input checks shared by the model constructors.

Each check raises :class:`hbis.errors.ModelError` (a ``ValueError``) whose message
names the field and shows the offending value.
"""

from __future__ import annotations

import math

import numpy as np

from hbis.errors import ModelError


def finite(owner: str, field: str, value) -> float:
    """Return ``value`` as a finite float (a number: not a string or a boolean)."""
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise ModelError(f"{owner}.{field} must be a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{owner}.{field} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ModelError(f"{owner}.{field} must be finite, got {value!r}")
    return x


def positive(owner: str, field: str, value) -> float:
    """Return ``value`` as a finite float > 0."""
    x = finite(owner, field, value)
    if x <= 0.0:
        raise ModelError(f"{owner}.{field} must be > 0, got {value!r}")
    return x


def non_negative(owner: str, field: str, value) -> float:
    """Return ``value`` as a finite float >= 0."""
    x = finite(owner, field, value)
    if x < 0.0:
        raise ModelError(f"{owner}.{field} must be >= 0, got {value!r}")
    return x


def derived(owner: str, what: str, value: float) -> float:
    """Return ``value``, a product of validated fields (e.g. ``mu·axial_load_kN·count``), if it
    is finite; its fields are finite but their product may overflow to inf."""
    if not math.isfinite(value):
        raise ModelError(f"{owner}: {what} overflows the float range (= {value!r})")
    return value


def count(owner: str, field: str, value) -> int:
    """Return ``value`` as an int >= 1."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ModelError(f"{owner}.{field} must be an integer >= 1, got {value!r}")
    return int(value)


def array(owner: str, field: str, value, shape: tuple[int | None, ...]) -> np.ndarray:
    """Return ``value`` as a read-only finite float array of the given shape.

    ``None`` in ``shape`` accepts any length along that axis.
    """
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"{owner}.{field} must be numeric, got {value!r}") from None
    if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
        want = "×".join("n" if s is None else str(s) for s in shape) or "scalar"
        raise ModelError(f"{owner}.{field} must have shape {want}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ModelError(f"{owner}.{field} must be finite, got {value!r}")
    a.setflags(write=False)
    return a
