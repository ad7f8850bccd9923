"""Exception hierarchy of hbis.

Every error that hbis raises on purpose derives from :class:`HbisError`, so that the
command line can print its message and exit non-zero without a traceback.
Input validation errors also derive from :class:`ValueError`, so that ordinary
Python code may catch them as such.
"""

from __future__ import annotations

__all__ = [
    "HbisError",
    "ModelError",
    "ConfigError",
    "RecordError",
    "SolverError",
    "SolverNotFound",
    "StepError",
]


class HbisError(Exception):
    """Base class of every error raised by hbis."""


class ModelError(HbisError, ValueError):
    """A model description (device, superstructure, building) is invalid."""


class ConfigError(HbisError, ValueError):
    """A configuration file or mapping is invalid."""


class RecordError(HbisError, ValueError):
    """A record file (test, ground motion, device test) is malformed."""


class SolverError(HbisError):
    """A per-step QP backend failed or is misused."""


class SolverNotFound(SolverError, ValueError):
    """An unknown or uninstalled backend name was requested."""


class StepError(SolverError):
    """A time step could not be solved to the required accuracy."""
