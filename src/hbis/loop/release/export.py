"""The augmented model of a release-test diagnosis as config files, and their channels.

Each test of a diagnosis has its own isolation (and mass from its push force); the superstructure
and the effects are shared. :func:`model_configs` writes, per test, the config (the schema of
:mod:`hbis.config`: devices, any superstructure with its added DOFs, ``[[sensors]]``) of the
final model and of the refitted base model; ``hbis simulate`` reruns them and ``hbis earthquake``
runs them under ground motions. :func:`config_channels` simulates a config file's release test
with the engine's single-run time loop (:func:`hbis.engine.simulate`) and reads the compared
channels the way the records are read: from the slip onset, through the config's sensors.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from hbis.config import Config, config_toml
from hbis.identify.datasets import IsolationData
from hbis.loop.release.residuals import compared_channels, measured_channels, nrmse_pct

__all__ = ["model_configs", "config_channels", "config_errors"]


def model_configs(diagnosis, data: Mapping[str, IsolationData]) -> dict[str, dict[str, str]]:
    """Config texts of every test of ``diagnosis``: ``{test id: {"final": text, "base": text}}``.

    Parameters
    ----------
    diagnosis : hbis.loop.release.diagnose.Diagnosis
    data : mapping
        Test id → IsolationData of the tests (training and validation).
    """
    from hbis.loop.release.effects import sensor_model
    from hbis.model.loads import Release

    base = diagnosis.base_model
    iso_final = {**diagnosis.final.isolation, **diagnosis.heldout_isolation}
    iso_base = {**diagnosis.base.isolation, **diagnosis.heldout_isolation_before}
    out = {}
    for t, d in data.items():
        release = Release(d.u0, base.ramp_s)
        duration = round((d.disp.shape[1] + 2) * d.dt + base.ramp_s, 6)
        texts = {}
        for label, fit, isos, model in (("final", diagnosis.final, iso_final, base),
                                        ("base", diagnosis.base, iso_base, diagnosis.base_model_before or base)):
            building = model.building(isos[t], fit.effects)
            texts[label] = config_toml(
                building, release, d.dt, duration, sensors=sensor_model(fit.effects),
                comment=f"{'Augmented' if label == 'final' else 'Base'} model of test {t} from hbis diagnose: "
                        f"{fit.label()};\nrelease from u0 = {d.u0} m; channels are read from the slip onset.")
        out[t] = texts
    return out


def config_channels(config: Config, data: IsolationData) -> dict[str, np.ndarray]:
    """The compared channels (:func:`~hbis.loop.release.residuals.compared_channels`) of a config's
    release test on the samples of ``data``, sensors applied."""
    from hbis.engine import simulate

    res = simulate(config)
    t = np.arange(data.disp.shape[1]) * data.dt + config.load.slip_delay(config.building)
    fields = {"disp": res.u, "vel": res.v, "acc": res.a_abs}
    sensors = {s.channel: s for s in config.sensors}
    out = {}
    for name, (quantity, level) in compared_channels(data).items():
        x = np.interp(t, res.time, fields[quantity][:, level])
        out[name] = sensors[name].apply(x, data.dt) if name in sensors else x
    return out


def config_errors(config: Config, data: IsolationData) -> dict[str, float]:
    """Channel NRMSE [%] of a config's release test against the record ``data``."""
    ch = config_channels(config, data)
    return {k: float(nrmse_pct(m, ch[k])) for k, m in measured_channels(data).items()}
