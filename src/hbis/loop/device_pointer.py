"""Pointer at what a device model still lacks: where the residual's energy sits, in physical terms.

For every record the residual of the final model (measured − model force, kN) is split

* by **phase** of the motion — *at rest* (the stroke still), *transition* (moving, the model force
  between its slip levels: after a reversal or a stop), *sliding* (moving at a slip level), and
  *fast force collapses* (the measured force loses more than half of its magnitude within
  :data:`COLLAPSE_S` while the stroke keeps its direction, a window of 3·:data:`COLLAPSE_S`
  around each);
* by **frequency band** of the residual (Welch spectrum, bands in Hz);
* against normalised **state features** (one at a time: the share of the residual variance a
  least-squares fit on that feature alone explains);
* on **strokes between reversals shorter than any training record holds** (held-out records):
  where the record asks for behaviour the training tests do not show;

and compared with the record's own **noise floor**: the force noise measured where the stroke is
still (quiet segments), from second differences (``var(Δ²F)/6`` for white noise, by the median
absolute deviation), else over the whole record. Only residual energy above that floor is attributed. The result is one screen of
sentences (:attr:`Pointer.text`) and the numbers behind them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hbis.loop.residuals import reversal_state, residual_spectrum

__all__ = ["COLLAPSE_S", "RecordPointer", "Pointer", "record_pointer", "pointer"]

#: Time within which a force collapse happens [s].
COLLAPSE_S = 0.010
#: Bands of the residual spectrum [Hz] (the last one ends at the Nyquist frequency).
BANDS_HZ = (0.0, 1.0, 5.0, 20.0, 100.0)
#: A stroke is still where it moves less than this many resolution steps over 0.25 s.
_QUIET_STEPS = 4


@dataclass(frozen=True)
class RecordPointer:
    """Where one record's residual sits.

    Attributes
    ----------
    name : str
    residual_ms, noise_ms : float
        Mean square of the residual and of the force noise [kN²].
    phase_share : dict[str, float]
        Share of the residual energy above the noise floor in each phase (sums to 1).
    phase_time : dict[str, float]
        Share of the record's time in each phase.
    band_share : dict[str, float]
        Share of the residual energy in each frequency band.
    feature_share : dict[str, float]
        Share of the residual variance each state feature explains alone.
    collapses : int
        Number of fast force collapses.
    short_share, short_time : float
        Share of the excess energy, and of the time, on strokes between reversals shorter than
        the shortest one of the training records (NaN when that length is not given).
    min_stroke_m : float
        Shortest complete stroke between two reversals of this record [m].
    """

    name: str
    residual_ms: float
    noise_ms: float
    phase_share: dict[str, float]
    phase_time: dict[str, float]
    band_share: dict[str, float]
    feature_share: dict[str, float]
    collapses: int
    short_share: float = float("nan")
    short_time: float = float("nan")
    min_stroke_m: float = float("nan")

    def as_dict(self) -> dict:
        return {"name": self.name, "residual_ms_kN2": self.residual_ms, "noise_floor_ms_kN2": self.noise_ms,
                "phase_share": self.phase_share, "phase_time_share": self.phase_time,
                "band_share": self.band_share, "feature_share": self.feature_share, "collapses": self.collapses,
                "short_stroke_share": None if np.isnan(self.short_share) else self.short_share,
                "short_stroke_time_share": None if np.isnan(self.short_time) else self.short_time,
                "min_stroke_m": None if np.isnan(self.min_stroke_m) else self.min_stroke_m}


def _noise(force: np.ndarray, quiet: np.ndarray) -> float:
    """White-noise variance of the force from its second differences, ``var(Δ²F)/6``, by the
    median absolute deviation (robust to the few jumps of a stick–slip force), on the still
    segments when they hold over 100 samples, else over the whole record."""
    d2 = force[2:] - 2 * force[1:-1] + force[:-2]
    q = quiet[1:-1]
    sel = d2[q] if q.sum() > 100 else d2
    mad = 1.4826 * float(np.median(np.abs(sel - np.median(sel))))
    return mad**2 / 6.0


def _quiet(u: np.ndarray, dt: float) -> np.ndarray:
    steps = np.abs(np.diff(u))
    steps = steps[steps > 0]
    res = float(np.median(steps)) if steps.size else 0.0
    w = max(int(round(0.25 / dt)), 2)
    pad = np.pad(u, (w // 2, w - w // 2 - 1), mode="edge")
    win = np.lib.stride_tricks.sliding_window_view(pad, w)
    return (win.max(axis=1) - win.min(axis=1)) <= _QUIET_STEPS * res


def _collapses(force: np.ndarray, direction: np.ndarray, dt: float, level: float) -> tuple[np.ndarray, int]:
    lag = max(int(round(COLLAPSE_S / dt)), 1)
    a = np.abs(force)
    before, now = a[:-lag], a[lag:]
    same = direction[:-lag] == direction[lag:]
    hit = np.flatnonzero((before > 0.5 * level) & (now < 0.5 * before) & same)
    mask = np.zeros(force.size, dtype=bool)
    count, last = 0, -10 * lag
    for i in hit:
        if i > last + 2 * lag:
            count += 1
        last = i
        mask[max(i - lag, 0):i + 2 * lag + 1] = True
    return mask, count


def _legs(st) -> tuple[np.ndarray, float]:
    """Per sample, the length [m] of its stroke between two reversals; and the shortest complete
    one (the last leg, cut by the end of the record, is not counted)."""
    leg = np.concatenate([[0], np.cumsum(np.diff(st.time_since) < 0)])
    length = np.zeros(leg.max() + 1)
    np.maximum.at(length, leg, st.distance_since)
    complete = length[:-1] if length.size > 1 else length
    return length[leg], float(complete.min())


def record_pointer(name: str, u: np.ndarray, dt: float, force: np.ndarray, model_force: np.ndarray,
                   levels: tuple[float, float], short_stroke_m: float | None = None) -> RecordPointer:
    """Pointer of one record: stroke ``u`` [m], measured and model force [kN], model slip levels
    ``levels`` = (F_pos, F_neg) [kN] (the 'transition' phase is where the model force is below
    90 % of the level of its direction); ``short_stroke_m``: strokes between reversals shorter
    than this [m] (the shortest of the training records) are counted apart."""
    r = force - model_force
    st = reversal_state(u, dt)
    leg_length, min_leg = _legs(st)
    quiet = _quiet(u, dt)
    noise = _noise(force, quiet)
    level = np.where(st.direction > 0, levels[0], levels[1])
    collapse, count = _collapses(force, st.direction, dt, min(levels))
    phase = np.where(quiet, "at rest", np.where(np.abs(model_force) < 0.9 * level, "transition", "sliding"))
    phase = np.where(collapse, "fast force collapse", phase)
    names = ("at rest", "transition", "sliding", "fast force collapse")
    excess = np.maximum(r**2 - noise, 0.0)
    tot = float(excess.sum()) or 1.0
    share = {p: float(excess[phase == p].sum() / tot) for p in names}
    ptime = {p: float(np.mean(phase == p)) for p in names}
    f, psd = residual_spectrum(r, dt)
    edges = [*BANDS_HZ, f[-1] + 1e-9]
    ptot = float(psd.sum()) or 1.0
    bands = {f"{lo:g}-{hi:.0f} Hz": float(psd[(f >= lo) & (f < hi)].sum() / ptot) for lo, hi in zip(edges, edges[1:])}
    v = st.v
    vs = float(np.max(np.abs(v))) or 1.0
    lam = max(float(np.max(np.abs(u - np.median(u)))), 1e-9)
    feats = {
        "velocity v/v_max": v / vs,
        "sign of v": np.sign(v),
        "stroke u/u_max": (u - np.median(u)) / lam,
        "distance since reversal, dir·exp(-s/(0.1 u_max))": st.direction * np.exp(-st.distance_since / (0.1 * lam)),
        "force rate dF/dt (measured)": np.gradient(force, dt),
    }
    rc = r - r.mean()
    rr = float(rc @ rc) or 1.0
    fshare = {}
    for k, x in feats.items():
        xc = x - x.mean()
        xx = float(xc @ xc)
        fshare[k] = float((xc @ rc) ** 2 / (xx * rr)) if xx > 0 else 0.0
    short = leg_length < short_stroke_m if short_stroke_m else None
    return RecordPointer(name, float(np.mean(r**2)), noise, share, ptime, bands, fshare, count,
                         float(excess[short].sum() / tot) if short is not None else float("nan"),
                         float(np.mean(short)) if short is not None else float("nan"), min_leg)


@dataclass(frozen=True)
class Pointer:
    """Pointers of every record and the sentences an engineer reads.

    Attributes
    ----------
    records : tuple of RecordPointer
    train_collapses : int
        Fast force collapses in the training records (an effect the model could have learnt).
    text : tuple of str
    """

    records: tuple[RecordPointer, ...]
    train_collapses: int
    text: tuple[str, ...]

    def as_dict(self) -> dict:
        return {"text": list(self.text), "train_collapses": self.train_collapses,
                "records": [r.as_dict() for r in self.records]}


def pointer(records: Sequence[tuple[str, np.ndarray, float, np.ndarray, np.ndarray]], levels: tuple[float, float],
            training: Sequence[str]) -> Pointer:
    """Pointers of ``records`` = (name, u [m], dt [s], measured force, model force [kN]) and one screen of text.

    ``training`` names the training records (for "seen in no training record").
    """
    mins = [_legs(reversal_state(u, dt))[1] for n, u, dt, _, _ in records if n in training]
    shortest = min(mins) if mins else None
    recs = tuple(record_pointer(n, u, dt, f, m, levels, None if n in training else shortest)
                 for n, u, dt, f, m in records)
    n_train = sum(r.collapses for r in recs if r.name in training)
    lines = []
    for r in recs:
        snr = r.residual_ms / r.noise_ms if r.noise_ms > 0 else float("inf")
        role = "training" if r.name in training else "held out"
        level = (f"{snr:.0f}× the force-noise floor's energy" if snr >= 1.5 else "at the force-noise floor")
        lines.append(f"{r.name} ({role}): residual RMS {np.sqrt(r.residual_ms):.2f} kN, {level} "
                     f"({np.sqrt(r.noise_ms):.3f} kN RMS).")
        if snr < 1.5:
            continue
        top = sorted(r.phase_share.items(), key=lambda kv: -kv[1])
        parts = [f"{100 * s:.0f} % {p} ({100 * r.phase_time[p]:.0f} % of the time)" for p, s in top if s >= 0.05]
        lines.append("  phase: " + "; ".join(parts) + ".")
        if r.collapses and r.phase_share["fast force collapse"] >= 0.1:
            seen = (f"{n_train} in the training records" if n_train else "seen in no training record")
            lines.append(f"  {r.collapses} fast force collapses (|F| halves within {COLLAPSE_S * 1e3:.0f} ms "
                         f"while the stroke keeps its direction) hold {100 * r.phase_share['fast force collapse']:.0f} % "
                         f"of the excess energy; {seen}: an effect outside the library (a release of the band "
                         f"or of the linkage), not a parameter to tune.")
        if not np.isnan(r.short_share) and r.short_share >= 0.1:
            lines.append(f"  {100 * r.short_share:.0f} % of the excess energy lies on strokes between reversals "
                         f"shorter than any training record holds (< {shortest * 1e3:.2g} mm; "
                         f"{100 * r.short_time:.0f} % of the time, shortest {r.min_stroke_m * 1e3:.2g} mm): "
                         f"behaviour the training tests do not show; a test with such small reversals would.")
        band = max(r.band_share.items(), key=lambda kv: kv[1])
        lines.append(f"  band: {100 * band[1]:.0f} % of the residual energy in {band[0]}"
                     + "".join(f", {100 * s:.0f} % in {b}" for b, s in sorted(r.band_share.items(), key=lambda kv: -kv[1])[1:3]
                               if s >= 0.05) + ".")
        feat = sorted(r.feature_share.items(), key=lambda kv: -kv[1])[:2]
        lines.append("  explained alone by: " + ", ".join(f"{k} {100 * v:.0f} %" for k, v in feat) + ".")
    return Pointer(recs, n_train, tuple(lines))
