"""The loop on release tests (building model): residuals, candidate effects, diagnosis (issue 5).

Modules
-------
residuals
    Per-channel residuals, the isolation-force residual along the measured base motion, spectra,
    residual against the state, generic state features.
effects
    The candidate building-level effects (model and sensor effects) and the batched engine run
    of an augmented model.
diagnose
    Probes, warm-started refits, held-out and BIC decisions, sparse regression of what is left;
    :func:`diagnose_release` runs it on a dataset folder.
"""

from hbis.loop.release.diagnose import Diagnosis, diagnose_release, diagnose_release_data

__all__ = ["Diagnosis", "diagnose_release", "diagnose_release_data"]
