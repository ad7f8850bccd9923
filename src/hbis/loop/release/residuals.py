"""Residuals of a release test against a building model (issue 5, part 1).

Compared channels (:func:`compared_channels`): the base displacement ``u_b`` [m] (the measured
displacement transducer), the base velocity ``v_b`` [m/s] and the absolute acceleration of every
level [m/s²] under its accelerometer's name, all from the processed record
(:class:`hbis.identify.datasets.IsolationData`; time 0 = slip onset). The error of a channel is the
NRMSE in percent, 100·RMS(model − measured)/RMS(measured) (:func:`nrmse_pct`).

Isolation force (:func:`isolation_force_residual`). In free vibration nothing but the isolation
acts on the building, so the isolation force is the inertia force of all masses,

    F_iso,meas(t) = −Σ_i m_i a_i,abs(t)        (Eq 3.3 with p = 0; masses of the identified model),

and the model's isolation force is evaluated *along the measured base motion*: the rubber groups
driven by the measured u_b (exact bilinear return map, starting on the loading branch at u0),
the viscous dampers c·v_b, and the sliders at their capacity μ(|v_b|)N·sign(v_b) while the base
moves (|v_b| above ``v_stop``), clipped to the capacity while it rests. Their difference is the
force the model lacks; :func:`residual_vs_state` bins it on displacement, velocity and time since
the last stop, :func:`residual_spectrum` gives its amplitude spectrum, and
:func:`state_features` the generic regressors of the sparse regression.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from hbis.errors import ConfigError
from hbis.identify.datasets import IsolationData
from hbis.model import Building

__all__ = [
    "compared_channels",
    "measured_channels",
    "nrmse_pct",
    "ChannelResiduals",
    "channel_residuals",
    "rubber_force",
    "IsolationForceResidual",
    "isolation_force_residual",
    "residual_spectrum",
    "StateProfile",
    "residual_vs_state",
    "time_since_stop",
    "state_features",
]

#: Speed below which the base counts as resting [m/s] (0.1 % of the twins' peak speed; well
#: above the velocity noise of the processed records, ~1e-5 m/s).
V_STOP = 2e-4


def compared_channels(data: IsolationData) -> dict[str, tuple[str, int]]:
    """Channel name → (quantity, level) of the compared channels (module notes)."""
    out = {"u_b": ("disp", 0), "v_b": ("vel", 0)}
    for level, name in enumerate(data.channels):
        out[name] = ("acc", level)
    return out


def measured_channels(data: IsolationData) -> dict[str, np.ndarray]:
    """The measured compared channels, name → (n_samples,)."""
    src = {"disp": data.disp, "vel": data.vel, "acc": data.acc}
    return {name: np.asarray(src[q][level], dtype=float) for name, (q, level) in compared_channels(data).items()}


def nrmse_pct(measured: np.ndarray, model: np.ndarray) -> np.ndarray:
    """100·RMS(model − measured)/RMS(measured) over the last axis (model may be batched)."""
    measured = np.asarray(measured, dtype=float)
    den = np.sqrt(np.mean(measured**2))
    if not den > 0:
        raise ConfigError("nrmse: the measured channel is identically zero")
    return 100 * np.sqrt(np.mean((np.asarray(model) - measured) ** 2, axis=-1)) / den


@dataclass(frozen=True)
class ChannelResiduals:
    """Per-channel residuals (model − measured) and errors of one test.

    Attributes
    ----------
    residual : dict
        Channel → (n_samples,), in the channel's unit.
    nrmse : dict
        Channel → NRMSE [%].
    """

    residual: dict[str, np.ndarray]
    nrmse: dict[str, float]

    @property
    def mean(self) -> float:
        """Mean NRMSE over the channels [%]."""
        return float(np.mean(list(self.nrmse.values())))


def channel_residuals(measured: Mapping[str, np.ndarray], model: Mapping[str, np.ndarray]) -> ChannelResiduals:
    """Residuals and NRMSE of every channel of ``measured`` (``model`` holds the same names)."""
    missing = sorted(set(measured) - set(model))
    if missing:
        raise ConfigError(f"channel residuals: the model lacks channel(s) {missing}")
    res = {k: np.asarray(model[k], dtype=float) - v for k, v in measured.items()}
    return ChannelResiduals(res, {k: float(nrmse_pct(v, model[k])) for k, v in measured.items()})


def rubber_force(building: Building, u: np.ndarray, u0: float) -> np.ndarray:
    """Force of the base rubber bearings along the base displacement ``u`` [m] → [kN], each
    from the end of a monotonic loading branch to ``u0``
    (:meth:`hbis.model.BilinearBearing.force_history`)."""
    u = np.asarray(u, dtype=float)
    return sum((b.force_history(u, u0) for b in building.bearings if b.dof == 0), np.zeros_like(u))


def _capacity(building: Building, v: np.ndarray) -> np.ndarray:
    """Sliding capacity of the base sliders at velocity v [m/s] → [kN]."""
    return sum((s.capacity(v) for s in building.sliders if s.dof == 0), np.zeros_like(v))


@dataclass(frozen=True)
class IsolationForceResidual:
    """Measured and model isolation force along the measured base motion of one test.

    Attributes
    ----------
    time : ndarray (n,)
        s from the slip onset.
    u, v : ndarray (n,)
        Measured base displacement [m] and velocity [m/s].
    measured, model, residual : ndarray (n,)
        −Σ m_i a_i,abs, the model's device forces, and their difference [kN].
    """

    time: np.ndarray
    u: np.ndarray
    v: np.ndarray
    measured: np.ndarray
    model: np.ndarray
    residual: np.ndarray

    @property
    def moving(self) -> np.ndarray:
        """Samples where the base moves (|v| > V_STOP)."""
        return np.abs(self.v) > V_STOP


def isolation_force_residual(data: IsolationData, building: Building) -> IsolationForceResidual:
    """The isolation-force residual of ``data`` against ``building`` (module notes).

    The masses are the building's base mass and floor masses for the measured levels (an
    unobserved extra DOF, e.g. an appendage, is carried by its roof).
    """
    n_lev = data.acc.shape[0]
    masses = np.concatenate([[building.base_mass],
                             building.superstructure.masses if building.superstructure is not None else []])
    if masses.size < n_lev:
        raise ConfigError(f"test {data.test_id}: {n_lev} accelerometer levels but the model has {masses.size} DOFs")
    masses = masses[:n_lev].copy()
    masses[-1] += building.total_mass - masses.sum()
    measured = -(masses[:, None] * data.acc).sum(axis=0)
    u, v = data.disp[0], data.vel[0]
    elastic = rubber_force(building, u, data.u0)
    c = sum(d.c * d.count for d in building.dampers if d.dof == 0)
    cap = _capacity(building, v)
    moving = np.abs(v) > V_STOP
    friction = np.where(moving, cap * np.sign(v), np.clip(measured - elastic - c * v, -cap, cap))
    model = elastic + c * v + friction
    return IsolationForceResidual(np.arange(u.size) * data.dt, u, v, measured, model, measured - model)


def residual_spectrum(x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum of a residual (Hann window): frequencies [Hz], amplitudes."""
    x = np.asarray(x, dtype=float)
    w = np.hanning(x.size)
    a = 2 * np.abs(np.fft.rfft((x - x.mean()) * w)) / w.sum()
    return np.fft.rfftfreq(x.size, dt), a


def time_since_stop(v: np.ndarray, dt: float) -> np.ndarray:
    """Time since the base last rested or reversed (|v| ≤ V_STOP or a sign change) [s]."""
    v = np.asarray(v, dtype=float)
    event = np.abs(v) <= V_STOP
    event[1:] |= np.sign(v[1:]) != np.sign(v[:-1])
    event[0] = True
    last = np.maximum.accumulate(np.where(event, np.arange(v.size), 0))
    return (np.arange(v.size) - last) * dt


@dataclass(frozen=True)
class StateProfile:
    """A residual binned on the state: bin centres and mean residual per bin, for each state.

    Attributes
    ----------
    bins : dict
        State name (``"u"`` m, ``"v"`` m/s, ``"t_stop"`` s) → (centres, mean residual, count).
    """

    bins: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]


def residual_vs_state(residual: np.ndarray, u: np.ndarray, v: np.ndarray, dt: float, n_bins: int = 20,
                      mask: np.ndarray | None = None) -> StateProfile:
    """Mean residual in ``n_bins`` equal-count bins of u, v and time since the last stop."""
    r = np.asarray(residual, dtype=float)
    sel = np.ones(r.size, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    states = {"u": np.asarray(u, dtype=float), "v": np.asarray(v, dtype=float), "t_stop": time_since_stop(v, dt)}
    out = {}
    for name, s in states.items():
        x, y = s[sel], r[sel]
        edges = np.unique(np.quantile(x, np.linspace(0, 1, n_bins + 1)))
        k = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, edges.size - 2)
        cnt = np.bincount(k, minlength=edges.size - 1)
        mean = np.bincount(k, weights=y, minlength=edges.size - 1) / np.maximum(cnt, 1)
        out[name] = (0.5 * (edges[1:] + edges[:-1]), mean, cnt)
    return StateProfile(out)


def state_features(u: np.ndarray, v: np.ndarray, dt: float) -> tuple[tuple[str, ...], np.ndarray]:
    """Generic regressors of an isolation-force residual, each scaled to unit RMS.

    Powers and signs of the base displacement and velocity, a velocity-saturation family and
    the time since the last stop or reversal: names and the matrix (n_samples, n_features).
    """
    u, v = np.asarray(u, dtype=float), np.asarray(v, dtype=float)
    us, vs = u / np.sqrt(np.mean(u**2)), v / np.sqrt(np.mean(v**2))
    ts = time_since_stop(v, dt)
    cols = {
        "u": us, "v": vs, "u^2": us**2, "u|u|": us * np.abs(us), "u^3": us**3, "v|v|": vs * np.abs(vs),
        "v^3": vs**3, "sign(v)": np.sign(v), "|u|": np.abs(us), "|v|": np.abs(vs), "u v": us * vs,
        "sign(v)|u|": np.sign(v) * np.abs(us), "sign(v) t_stop": np.sign(v) * ts,
    }
    for v_ref in (0.003, 0.01, 0.03, 0.1):
        cols[f"sign(v) exp(-|v|/{v_ref})"] = np.sign(v) * np.exp(-np.abs(v) / v_ref)
    names = tuple(cols)
    X = np.column_stack([cols[n] for n in names])
    rms = np.sqrt(np.mean(X**2, axis=0))
    return names, X / np.where(rms > 0, rms, 1.0)
