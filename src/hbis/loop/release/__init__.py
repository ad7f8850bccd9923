"""The loop on release tests (building model).

Modules
-------
residuals
    Per-channel residuals, the isolation-force residual along the measured base motion, spectra,
    residual against the state, generic state features.
effects
    The candidate building-level effects (families, null values, engine forms; sensor effects)
    and the compared channels of an augmented model.
diagnose
    The release-test problem on :mod:`hbis.loop.core`: probes from the null values, refits,
    held-out and BIC decisions, findings; :func:`diagnose_release` runs it on a dataset folder.
pointer
    Where the unexplained residual sits: channel, band, phase, state features.
export
    The augmented model of each test as a config file, and the channels rerun from it.
"""

from hbis.loop.release.diagnose import Diagnosis, diagnose_release, diagnose_release_data

__all__ = ["Diagnosis", "diagnose_release", "diagnose_release_data"]
