"""hbis — simulation and identification of hybrid base-isolated buildings.

Layers (bottom to top): :mod:`hbis.model` (building and load descriptions),
:mod:`hbis.engine` (MLF time stepping on interchangeable QP backends),
:mod:`hbis.signal` (record processing), :mod:`hbis.identify` (CMA-ES
identification), :mod:`hbis.loop` (residual diagnosis), :mod:`hbis.earthquake`.
Units are SI with structural units throughout: kN, m, s, t.

The jobs a user runs from Python, each returning one result dataclass whose field docs
give the units:

* ``hbis.simulate(model, load=None, *, dt, duration, solver, options, fallback)`` —
  :func:`hbis.engine.simulate`: a :class:`Building` with its load, time step and duration, or a
  parsed :class:`Config` (keywords override the file) → :class:`SimulationResult`;
* ``hbis.process(record, options=None, **overrides)`` — :func:`hbis.signal.process.process_test`:
  one raw release-test record (:func:`hbis.io.records.load_test`) → :class:`ProcessedTest`;
* ``hbis.identify(record, ...)`` — :func:`hbis.identify.pipeline.identify_building`: one processed
  test (:func:`hbis.identify.datasets.load_processed`) → :class:`BuildingIdentification`;
* ``hbis.earthquake(config, records, ...)`` — :func:`hbis.earthquake.response.run_study`: the
  building of a config under a set of ground-motion records → :class:`StudyResult`;
* ``hbis.diagnose(folder, train=None, validate=None, ...)`` — :func:`hbis.loop.dataset.diagnose_dataset`:
  the residual of a dataset's identified model traced to the effects it lacks → the release-test
  or device-test diagnosis.

The descriptions they take: :class:`Building`, :class:`Superstructure`, the devices
(:class:`BilinearBearing`, :class:`CoulombSliders`, :class:`VelocityDependentSliders`,
:class:`ViscousDamper`), the loads (:class:`Release`, :class:`GroundAcceleration`,
:class:`ForceHistory`), :func:`load_config` and :class:`Config`.

``hbis.identify`` and ``hbis.earthquake`` are also the subpackages of those names (a
package attribute cannot be both a module and a function: importing ``hbis.identify.stage1``
sets ``hbis.identify`` to the package).  They are made callable, whoever imports them first:
``hbis.identify(record, ...)`` calls :func:`~hbis.identify.pipeline.identify_building`,
``hbis.earthquake(config, records, ...)`` calls :func:`~hbis.earthquake.response.run_study`
(looked up at each call), and ``hbis.identify.stage1`` etc. stay the modules.

The names below are imported when first read, so that ``import hbis`` and
``hbis --help`` load neither the compiled engine (numba) nor the QP backends.
"""

from __future__ import annotations

import importlib
import sys
import types

from hbis._lazy import exports

__version__ = "0.1.0"

#: Public name -> the module that defines it (imported when the name is first read).
_LAZY = {
    "simulate": "hbis.engine.timeloop",
    "SimulationResult": "hbis.engine.timeloop",
    "ProcessedTest": "hbis.signal.process",
    "BuildingIdentification": "hbis.identify.pipeline",
    "StudyResult": "hbis.earthquake.response",
    "BilinearBearing": "hbis.model",
    "Building": "hbis.model",
    "CoulombSliders": "hbis.model",
    "Superstructure": "hbis.model",
    "VelocityDependentSliders": "hbis.model",
    "ViscousDamper": "hbis.model",
    "ForceHistory": "hbis.model",
    "GroundAcceleration": "hbis.model",
    "Release": "hbis.model",
    "Config": "hbis.config",
    "load_config": "hbis.config",
    "available_backends": "hbis.engine.backends",
    "HbisError": "hbis.errors",
}

#: Public name -> (module, name there), for a job exported under another name.
_ALIASES = {
    "process": ("hbis.signal.process", "process_test"),
    "diagnose": ("hbis.loop.dataset", "diagnose_dataset"),
}

#: Subpackage -> (module, function) of the job it is named after (calling the package calls it).
_JOBS = {
    "identify": ("hbis.identify.pipeline", "identify_building"),
    "earthquake": ("hbis.earthquake.response", "run_study"),
}

__all__ = sorted(["__version__", *_LAZY, *_ALIASES, *_JOBS])


def _job(package: str):
    """The function the subpackage ``package`` (``"hbis.identify"``) is called as."""
    module, name = _JOBS[package.rpartition(".")[2]]
    return getattr(importlib.import_module(module), name)


class _JobPackage(types.ModuleType):
    """A subpackage that is also the job it is named after: calling it calls that function."""

    def __call__(self, *args, **kwargs):
        return _job(self.__name__)(*args, **kwargs)

    @property
    def __signature__(self):
        import inspect

        return inspect.signature(_job(self.__name__))


class _Face(types.ModuleType):
    """The ``hbis`` module: a job subpackage becomes callable when the import system sets it here."""

    def __setattr__(self, name, value):
        if name in _JOBS and isinstance(value, types.ModuleType) and value.__name__ == f"{__name__}.{name}":
            value.__class__ = _JobPackage
        super().__setattr__(name, value)


_getattr, _dir = exports(__name__, _LAZY)


def __getattr__(name: str):
    if name in _JOBS:  # importing the subpackage sets it here (callable, through _Face)
        return importlib.import_module(f"{__name__}.{name}")
    if name in _ALIASES:
        module, attr = _ALIASES[name]
        value = getattr(importlib.import_module(module), attr)
        setattr(sys.modules[__name__], name, value)
        return value
    return _getattr(name)


def __dir__() -> list[str]:
    return sorted(set(_dir()) | set(_ALIASES) | set(_JOBS))


sys.modules[__name__].__class__ = _Face
