"""Identification of hybrid base-isolated buildings (thesis Chapter 3).

Modules, one job each:

* :mod:`~hbis.identify.cmaes` — IPOP-CMA-ES driver on a batched ``evaluate(X) -> f`` callable:
  bounds, restarts, repeatability, Dask, progress, checkpoints. Every stage plugs in here by
  supplying its own ``evaluate``.
* :mod:`~hbis.identify.fitness` — fitness functions (Eqs 3.2, 3.6, 3.18) and NRMSE.
* :mod:`~hbis.identify.labloop` — bilinear bearing parameters from a lab loop (Sec 3.2–3.3).
* :mod:`~hbis.identify.stage2` — fixed-base modal superstructure model and its identification
  (Sec 3.5).
* :mod:`~hbis.identify.stats` — repeatability, cross-test statistics, Table 3.4 properties.
"""

from hbis.identify.cmaes import IdentificationResult, ParameterSpace, RunResult, minimize

__all__ = ["IdentificationResult", "ParameterSpace", "RunResult", "minimize"]
