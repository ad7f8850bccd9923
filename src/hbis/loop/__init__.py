"""The loop: residual → missing effect → augmented model → error before and after (issue 5).

Modules
-------
device_models
    Device-test mode: force from an imposed stroke for every friction / hysteresis model.
effects
    The candidate library (frozen descriptions with physical parameters, bounds, signature).
residuals
    Residual against the state (displacement, velocity, time/distance since reversal), spectra,
    correlation with measured inputs, generic features.
diagnose
    Candidate ranking, warm-started refits, held-out and BIC decisions, sparse regression of what
    is left (device tests).
release
    The same loop on release tests with the building model.
"""
