"""Where an unexplained residual sits, in physical terms (release tests).

For every compared channel of the training tests, the residual (model − measured) is compared
with the channel's own noise floor; what stands above it is located in

* **band**: the share of the residual energy in octave-like frequency bands, against the share
  white noise would put there;
* **phase** of the record: the release (the first ``RELEASE_S`` after the slip onset), the
  sliding (until the base stops for good) and after the stop (the superstructure ringing down);
* **state**: which normalised state features of the base motion (displacement, velocity,
  their powers and signs, time since a stop — :func:`hbis.loop.release.residuals.state_features`)
  explain what share of the isolation-force residual, one feature at a time (R²).

The noise floor of a channel is that of its sensor noise, white at the sampling rate: estimated
from the measured channel itself as the robust spread of its first differences divided by √2
(:func:`hbis.signal.window.white_noise_sigma`; at 1 kHz the motion's own differences are far below the
noise of the twins' accelerometers, and the estimate is an upper bound otherwise).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from hbis.identify.datasets import IsolationData
from hbis.loop.release.residuals import V_STOP, IsolationForceResidual, measured_channels, state_features
from hbis.signal.window import white_noise_sigma

__all__ = ["RELEASE_S", "BANDS_HZ", "ChannelExcess", "Pointer", "phases", "point_at_residual"]

#: Length of the release phase after the slip onset [s].
RELEASE_S = 0.25
#: Frequency bands [Hz] of the band breakdown.
BANDS_HZ = ((0.0, 1.0), (1.0, 3.0), (3.0, 8.0), (8.0, 16.0), (16.0, 32.0), (32.0, np.inf))
#: A channel is named when its residual energy exceeds this multiple of its noise energy.
EXCESS = 2.0


@dataclass(frozen=True)
class ChannelExcess:
    """The residual of one channel against its noise floor (training tests pooled).

    Attributes
    ----------
    channel : str
    excess : float
        Residual energy over the energy of the noise floor (1: the residual is noise).
    band_hz : tuple of float
        The band holding the largest residual energy above noise [Hz].
    band_share : float
        Share of the channel's residual energy in that band.
    phase : str
        ``"release"``, ``"sliding"`` or ``"after the stop"``: the phase with the largest residual
        energy per sample above noise.
    phase_share : float
        Share of the channel's residual energy in that phase.
    """

    channel: str
    excess: float
    band_hz: tuple[float, float]
    band_share: float
    phase: str
    phase_share: float


@dataclass(frozen=True)
class Pointer:
    """Result of :func:`point_at_residual`.

    Attributes
    ----------
    channels : tuple of ChannelExcess
        Every compared channel, largest excess first.
    features : tuple of (str, float)
        State features of the isolation-force residual (moving samples) with the share of its
        variance each explains alone, largest first (the best five).
    text : str
        One screen an engineer can act on.
    """

    channels: tuple[ChannelExcess, ...]
    features: tuple[tuple[str, float], ...]
    text: str

    def as_dict(self) -> dict:
        return {"channels": [{"channel": c.channel, "excess_over_noise": c.excess, "band_hz": list(c.band_hz),
                              "band_share": c.band_share, "phase": c.phase, "phase_share": c.phase_share}
                             for c in self.channels],
                "state_features": [{"feature": n, "r2": r} for n, r in self.features],
                "text": self.text}


def phases(v_base: np.ndarray, dt: float) -> dict[str, np.ndarray]:
    """Masks of the phases of a release record over its samples (time 0 = slip onset): the
    release (the first :data:`RELEASE_S`), the sliding (until the measured base velocity
    ``v_base`` [m/s] last exceeds ``V_STOP``), and after the stop."""
    n = v_base.size
    t = np.arange(n) * dt
    moving = np.flatnonzero(np.abs(v_base) > V_STOP)
    stop = (moving[-1] + 1) if moving.size else 0
    return {"release": t < RELEASE_S, "sliding": (t >= RELEASE_S) & (np.arange(n) < stop),
            "after the stop": np.arange(n) >= stop}


def point_at_residual(train: Sequence[IsolationData], model: Mapping[str, Mapping[str, np.ndarray]],
                      force: Mapping[str, IsolationForceResidual]) -> Pointer:
    """Locate the residual of ``model`` (test id → channel → array (1, n) or (n,)) on ``train``
    (module notes); ``force`` gives the isolation-force residual of each test."""
    energy: dict[str, float] = {}
    noise: dict[str, float] = {}
    bands: dict[str, np.ndarray] = {}
    band_noise: dict[str, np.ndarray] = {}
    phase_e: dict[str, dict[str, float]] = {}
    phase_n: dict[str, dict[str, float]] = {}
    for d in train:
        meas = measured_channels(d)
        ph = phases(d.vel[0], d.dt)
        f = np.fft.rfftfreq(d.disp.shape[1], d.dt)
        for k, m in meas.items():
            x = np.asarray(model[d.test_id][k], dtype=float).reshape(-1)
            r = x - m
            if not np.all(np.isfinite(r)):
                continue
            sigma2 = white_noise_sigma(m) ** 2
            energy[k] = energy.get(k, 0.0) + float(r @ r)
            noise[k] = noise.get(k, 0.0) + sigma2 * r.size
            spec = np.abs(np.fft.rfft(r)) ** 2
            share = np.array([spec[(f >= lo) & (f < hi)].sum() for lo, hi in BANDS_HZ]) / max(spec.sum(), 1e-300)
            white = np.array([((f >= lo) & (f < hi)).sum() for lo, hi in BANDS_HZ]) / f.size
            bands[k] = bands.get(k, 0.0) + share * float(r @ r)
            band_noise[k] = band_noise.get(k, 0.0) + white * sigma2 * r.size
            pe, pn = phase_e.setdefault(k, {}), phase_n.setdefault(k, {})
            for name, mask in ph.items():
                pe[name] = pe.get(name, 0.0) + float(r[mask] @ r[mask])
                pn[name] = pn.get(name, 0.0) + sigma2 * int(mask.sum())
    rows = []
    for k in energy:
        above = bands[k] - band_noise[k]
        b = int(np.argmax(above))
        per = {p: (phase_e[k][p] - phase_n[k][p]) / max(phase_n[k][p], 1e-300) for p in phase_e[k]}
        p = max(per, key=per.get)
        rows.append(ChannelExcess(k, energy[k] / max(noise[k], 1e-300), BANDS_HZ[b],
                                  float(bands[k][b] / max(energy[k], 1e-300)), p,
                                  float(phase_e[k][p] / max(energy[k], 1e-300))))
    rows.sort(key=lambda c: -c.excess)
    features = _state_shares(train, force)
    return Pointer(tuple(rows), features, _text(rows, features))


def _state_shares(train: Sequence[IsolationData], force: Mapping[str, IsolationForceResidual]
                  ) -> tuple[tuple[str, float], ...]:
    names, X, r = None, [], []
    for d in train:
        fr = force.get(d.test_id)
        if fr is None or not fr.moving.any():
            continue
        names, Theta = state_features(fr.u, fr.v, d.dt)
        X.append(Theta[fr.moving])
        r.append(fr.residual[fr.moving])
    if not X:
        return ()
    X, r = np.vstack(X), np.concatenate(r)
    r = r - r.mean()
    if not r @ r > 0:
        return ()
    out = []
    for j, name in enumerate(names):
        x = X[:, j] - X[:, j].mean()
        if x @ x > 0:
            out.append((name, float((x @ r) ** 2 / (x @ x) / (r @ r))))
    out.sort(key=lambda t: -t[1])
    return tuple(out[:5])


def _band(b: tuple[float, float]) -> str:
    return f"above {b[0]:g} Hz" if not np.isfinite(b[1]) else f"{b[0]:g}–{b[1]:g} Hz"


def _text(rows: Sequence[ChannelExcess], features) -> str:
    loud = [c for c in rows if c.excess >= EXCESS]
    if not loud:
        return ("Every channel's residual is within twice its noise floor: nothing left that the data "
                "can point at.")
    lines = ["Residual above the noise floor (training tests):"]
    for c in loud:
        where = c.phase if c.phase == "after the stop" else f"in the {c.phase}"
        lines.append(f"  {c.channel}: {c.excess:.1f}× its noise energy; {c.band_share:.0%} of it at "
                     f"{_band(c.band_hz)}; {c.phase_share:.0%} {where}")
    if features:
        top = ", ".join(f"{n} (R² {r:.2f})" for n, r in features[:3])
        lines.append(f"Isolation-force residual while sliding follows: {top}.")
    return "\n".join(lines)
