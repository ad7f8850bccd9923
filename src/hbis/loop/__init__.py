"""The loop: residual → missing effect → augmented model → error before and after.

Modules
-------
core
    The diagnosis core: families, effect parameters with null values, candidate records, the
    acceptance rule, ambiguity, and the rounds (probe → refit the leaders → accept → repeat) that
    both problems below run.
dataset
    ``hbis.diagnose``: a dataset folder to the release-test or the device-test problem.
device, device_models, device_pointer, effects, residuals, diagnose
    Device tests (stroke imposed, force measured): the models, the candidate library, the
    residual tools, the device problem on the core, the pointer at what is left, the driver.
release
    Release tests with the building model.
"""
