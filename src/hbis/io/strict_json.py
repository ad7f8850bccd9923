"""Strict JSON for the command line and the reports.

``json.dumps`` writes NaN and ±inf as the bare words ``NaN`` and ``Infinity``,
which are not JSON: strict parsers (JavaScript's ``JSON.parse``, jq, most other
languages) reject the whole document.  :func:`dumps` writes them as ``null``
instead, wherever they occur (Python floats, numpy scalars and arrays, inside
lists, tuples and dicts, and in what a ``default`` hook returns), and converts
numpy scalars and arrays to plain numbers and lists.
"""

from __future__ import annotations

import json
import math
from typing import Any, Callable

__all__ = ["dumps", "strict"]


def strict(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by None, numpy scalars by Python
    numbers, numpy arrays and tuples by lists; dict keys that are numpy scalars
    become Python scalars, non-finite float keys their ``str``.  Other objects are
    returned unchanged (for ``json.dumps``'s ``default`` hook to handle)."""
    if isinstance(obj, float):  # also numpy.float64
        return float(obj) if math.isfinite(obj) else None
    if obj is None or isinstance(obj, (str, bool, int)):
        return obj
    if isinstance(obj, dict):
        return {_key(k): strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict(v) for v in obj]
    if type(obj).__module__ == "numpy":
        if hasattr(obj, "tolist"):  # ndarray and numpy scalars
            return strict(obj.tolist())
    return obj


def _key(key: Any) -> Any:
    if type(key).__module__ == "numpy" and hasattr(key, "item"):
        key = key.item()
    if isinstance(key, float) and not math.isfinite(key):
        return str(key)
    return key


def dumps(obj: Any, *, default: Callable[[Any], Any] | None = None, **kw: Any) -> str:
    """``json.dumps(obj, **kw)`` with non-finite floats written as ``null`` (see
    :func:`strict`) and ``allow_nan=False``, so the text is always valid JSON.
    ``default``, if given, converts other objects as in :func:`json.dumps`; its
    results are made strict too."""
    hook = None if default is None else (lambda o: strict(default(o)))
    kw.pop("allow_nan", None)
    return json.dumps(strict(obj), default=hook, allow_nan=False, **kw)
