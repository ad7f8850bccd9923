"""Lazy package exports: a package's public names imported on first use.

A package ``__init__`` lists which module defines each public name and gets a module-level
``__getattr__`` and ``__dir__`` (PEP 562) from :func:`exports`.  Importing the package then
costs only its own module; the defining module (and what it imports: numba, scipy.signal,
the QP solvers, ...) is imported the first time the name is read, and the value is cached in
the package namespace so later reads are plain attribute lookups.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping


def exports(package: str, names: Mapping[str, str]) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package`` exporting ``names`` (public name -> module).

    An unknown name raises :class:`AttributeError`, so ``from package import submodule``
    still falls back to importing the submodule.
    """

    def __getattr__(name: str):
        module = names.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(names))

    return __getattr__, __dir__
