"""The whole processing chain of a release test (thesis Ch 2): raw record → ProcessedTest.

Time 0 of the processed arrays is t1, the detected onset of the base motion
(the end of the initial stick after the push load starts to drop; see
docs/signal.md), which lies between two samples: every channel is re-read on the
grid that starts there (linear interpolation).  The arrays run to t2, the latest end of strong motion over all
signals; a signal whose own motion ended earlier is held at rest after its own
end (acceleration and velocity 0, absolute displacement u_res, relative 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from hbis.errors import ConfigError, RecordError
from hbis.io.records import TestRecord
from hbis.io.units import G
from hbis.signal.baseline import baseline_fit, end_conditions
from hbis.signal.response import drifts, e2_percent, filtered_refit, peak_abs, relative_to_base
from hbis.signal.window import StrongMotionWindow, detect_end, detect_onset

__all__ = ["ProcessOptions", "ProcessedTest", "process_test", "AUGUSTA_STORY_HEIGHTS_M"]

#: Story heights of the Augusta building, base slab → roof (m).
AUGUSTA_STORY_HEIGHTS_M = (4.25, 3.00, 3.00)


@dataclass(frozen=True)
class ProcessOptions:
    """Options of :func:`process_test`; None means automatic.

    Attributes
    ----------
    story_heights_m : tuple of float
        Story heights from the base slab up (m), one per floor.
    quiet_s : float
        Length of the quiet stretches that estimate the baseline levels at the
        window edges (s).
    lowcut_hz : float
        Corner of the zero-phase FIR low-cut filter of the relative response (Hz).
    t1_s, t2_s : float, optional
        Manual start (record time, s; between two samples if it is given so) and base end of
        strong motion (record time, s).
    eps1 : float, optional
        Manual threshold on dCSA_n/dt (1/s), Eq 2.8a.
    eps_v : float, optional
        Manual threshold on the normalised velocity distance d_v (Sec 2.3.2).
    trend_interval_s : (float, float), optional
        Manual interval of the post-event velocity trend (record time, s).
    """

    story_heights_m: tuple[float, ...] = AUGUSTA_STORY_HEIGHTS_M
    quiet_s: float = 2.0
    lowcut_hz: float = 0.30
    t1_s: float | None = None
    t2_s: float | None = None
    eps1: float | None = None
    eps_v: float | None = None
    trend_interval_s: tuple[float, float] | None = None


@dataclass(frozen=True)
class ProcessedTest:
    """Adjusted response of one release test.

    Arrays of shape (n_levels, n) have row 0 = base (level 0), rows 1..N the
    floors; relative and drift arrays have rows for levels 0..N and stories 1..N.

    Attributes
    ----------
    test_id : str
        Test identifier.
    dt : float
        Time step (s).
    time : numpy.ndarray
        Time from t1 (s); time[0] = 0.
    t1, t2 : float
        Record times (s) of the first and last sample of ``time`` (the grid that starts at t1,
        between two of the record's samples).
    t2_base : float
        Record time (s) of the end of the base motion.
    channels : tuple of str
        Acceleration channel of each level.
    windows, windows_rel : dict[str, StrongMotionWindow]
        Window of each absolute signal, and of each raw relative signal (floors); times in s.
    u0, u_res : float
        Boundary displacements (m).
    raw_acc : numpy.ndarray
        Raw accelerations re-read on the grid (m/s²).
    acc, vel, disp : numpy.ndarray
        Adjusted absolute acceleration (m/s²), velocity (m/s), displacement (m,
        relative to the fixed ground).
    rel_acc, rel_vel, rel_disp : numpy.ndarray
        Acceleration (m/s²), velocity (m/s) and displacement (m) relative to the base, from the
        adjusted absolute response (Eq 2.11).
    rel_acc_b, rel_vel_b, rel_disp_b : numpy.ndarray
        The same (m/s², m/s, m) from fitting the raw relative signals (Sec 2.6.2).
    rel_disp_filtered, rel_disp_b_filtered : numpy.ndarray
        Relative displacements after the low-cut filter and refitting (m).
    drift, drift_b, drift_filtered : numpy.ndarray
        Inter-story drift ratios (dimensionless, Δu/h) from rel_disp, rel_disp_b, rel_disp_filtered.
    base_disp_measured : numpy.ndarray or None
        Measured base displacement channel cut to the grid (m).
    e2 : float or None
        e² (%) of the adjusted vs measured base displacement over the base window (Eq 2.10).
    options : ProcessOptions
        The options the chain ran with (units in their field docs).
    """

    test_id: str
    dt: float
    time: np.ndarray
    t1: float
    t2: float
    t2_base: float
    channels: tuple[str, ...]
    windows: dict[str, StrongMotionWindow]
    windows_rel: dict[str, StrongMotionWindow]
    u0: float
    u_res: float
    raw_acc: np.ndarray
    acc: np.ndarray
    vel: np.ndarray
    disp: np.ndarray
    rel_acc: np.ndarray
    rel_vel: np.ndarray
    rel_disp: np.ndarray
    rel_acc_b: np.ndarray
    rel_vel_b: np.ndarray
    rel_disp_b: np.ndarray
    rel_disp_filtered: np.ndarray
    rel_disp_b_filtered: np.ndarray
    drift: np.ndarray
    drift_b: np.ndarray
    drift_filtered: np.ndarray
    base_disp_measured: np.ndarray | None
    e2: float | None
    options: ProcessOptions = field(default_factory=ProcessOptions)

    def peaks(self) -> dict[str, dict[str, float]]:
        """Peak table per channel (Tables 2.2, 2.3, 2.5–2.7).

        Keys per channel: acc_g, vel_mps, disp_m (absolute); for floors also
        rel_acc_g, rel_vel_mps, rel_disp_m, rel_disp_filtered_m, drift (route
        of Eq 2.11) and the same with suffix ``_b`` (raw relative signals).
        """
        table = {}
        pa, pv, pu = peak_abs(self.acc) / G, peak_abs(self.vel), peak_abs(self.disp)
        ra, rv, ru = peak_abs(self.rel_acc) / G, peak_abs(self.rel_vel), peak_abs(self.rel_disp)
        rab, rvb = peak_abs(self.rel_acc_b) / G, peak_abs(self.rel_vel_b)
        rub = peak_abs(self.rel_disp_b)
        ruf, rubf = peak_abs(self.rel_disp_filtered), peak_abs(self.rel_disp_b_filtered)
        dr, drb, drf = peak_abs(self.drift), peak_abs(self.drift_b), peak_abs(self.drift_filtered)
        for lev, name in enumerate(self.channels):
            row = {"acc_g": float(pa[lev]), "vel_mps": float(pv[lev]), "disp_m": float(pu[lev])}
            if lev > 0:
                row.update(
                    rel_acc_g=float(ra[lev]), rel_vel_mps=float(rv[lev]), rel_disp_m=float(ru[lev]),
                    rel_disp_filtered_m=float(ruf[lev]), drift=float(dr[lev - 1]),
                    drift_filtered=float(drf[lev - 1]), rel_acc_g_b=float(rab[lev]),
                    rel_vel_mps_b=float(rvb[lev]), rel_disp_m_b=float(rub[lev]),
                    rel_disp_filtered_m_b=float(rubf[lev]), drift_b=float(drb[lev - 1]),
                )
            table[name] = row
        return table


def _level_channels(record: TestRecord) -> tuple[list[str], str | None]:
    accs = record.channels_of("acceleration")
    levels = [record.channels[n].level for n in accs]
    if levels != list(range(len(levels))):
        raise RecordError(
            f"{record.path}: acceleration channels must cover levels 0..N once each, "
            f"got levels {levels} for {accs}"
        )
    disps = [n for n in record.channels_of("displacement") if record.channels[n].level == 0]
    return accs, (disps[0] if disps else None)


def _position(record: TestRecord, t_s: float, what: str) -> float:
    """``t_s`` [s] in samples from the record's start (between two samples)."""
    x = (t_s - record.time[0]) / record.dt
    if not 0 < x < len(record.time) - 1:
        raise RecordError(f"{what} = {t_s!r} s lies outside the record {record.path}")
    return float(x)


def _index(record: TestRecord, t_s: float, what: str) -> int:
    return int(round(_position(record, t_s, what)))


def _read_earlier(record: TestRecord, shift: float) -> TestRecord:
    """The record re-read ``shift`` ∈ [0, 1) samples earlier (linear interpolation; the first
    sample holds): sample m at time t_m − shift·dt, so that t1 falls on a sample."""
    if shift == 0.0:
        return record
    m = np.arange(len(record.time), dtype=float)
    return replace(record, time=record.time - shift * record.dt,
                   data={name: np.interp(m - shift, m, x) for name, x in record.data.items()})


def _window(record, name, acc, i1, eps1, options, *, i_from, override_end=None):
    """End detection for one signal, and its StrongMotionWindow."""
    trend = None
    if options.trend_interval_s is not None:
        a, b = options.trend_interval_s
        trend = (_index(record, a, "trend start"), _index(record, b, "trend end"))
    try:
        i2, eps_v, trend, sigma = detect_end(acc, record.dt, i1, i_from=i_from,
                                             eps_v=options.eps_v, trend_interval=trend)
    except RecordError as exc:
        raise RecordError(f"{record.path}: signal {name!r}: {exc}") from None
    if override_end is not None:
        i2 = override_end
    auto = all(getattr(options, k) is None for k in ("t1_s", "t2_s", "eps1", "eps_v", "trend_interval_s"))
    win = StrongMotionWindow(
        t1=float(record.time[i1]), t2=float(record.time[i2]), eps1=eps1, eps_v=eps_v,
        trend_interval=(float(record.time[trend[0]]), float(record.time[trend[1]])),
        sigma=sigma, automatic=auto,
    )
    return i2, win


def _fit(acc, dt, i1, i2, n, quiet_s, u_start, u_end):
    """Baseline-fit one signal on [i1, i2]; hold it at rest up to n samples."""
    ec = end_conditions(acc, dt, i1, i2, quiet_s)
    a, v, u, _ = baseline_fit(acc[i1:i2 + 1], dt, u_start=u_start, u_end=u_end,
                              a_start=ec.a_start, a_end=ec.a_end)
    pad = n - len(a)
    return (np.concatenate([a, np.zeros(pad)]), np.concatenate([v, np.zeros(pad)]),
            np.concatenate([u, np.full(pad, u_end)]))


def process_test(record: TestRecord, options: ProcessOptions | None = None, **overrides) -> ProcessedTest:
    """Run the processing chain of Ch 2 on one release test.

    1. Window (Sec 2.3): common start t1 from the base acceleration
       (:func:`~hbis.signal.window.detect_onset`, between two samples: every
       channel is re-read on the grid from t1); end of each signal from its
       raw velocity trend (:func:`~hbis.signal.window.detect_end`), floors and
       relative signals not before the base.
    2. Baseline fitting (Eqs 2.1–2.6) of each absolute acceleration with
       u(0) = u0, u(t_d) = u_res, and of each raw relative acceleration
       a_i − a_0 with zero end conditions.
    3. Relative response by Eq 2.11, low-cut filtering with refit (Sec 2.6.1),
       drifts, e² of the base displacement (Eq 2.10).

    Parameters
    ----------
    record : TestRecord
    options : ProcessOptions, optional
    **overrides
        Fields of :class:`ProcessOptions` replacing those of ``options``.

    Raises
    ------
    RecordError
        If the record lacks what the chain needs or a window cannot be placed.
    ConfigError
        If ``overrides`` names an unknown option.
    """
    base_options = options or ProcessOptions()
    unknown = sorted(set(overrides) - set(base_options.__dict__))
    if unknown:
        raise ConfigError(
            f"unknown processing option(s) {unknown}; known: {sorted(base_options.__dict__)}"
        )
    options = ProcessOptions(**{**base_options.__dict__, **overrides})
    names, disp_name = _level_channels(record)
    dt = record.dt
    base = record.data[names[0]]
    if options.t1_s is None:
        try:
            t1, eps1, _ = detect_onset(base, dt, eps1=options.eps1)
        except RecordError as exc:
            raise RecordError(f"{record.path}: channel {names[0]!r}: {exc}") from None
    else:
        t1 = _position(record, options.t1_s, "t1")
        eps1 = float("nan")
    i1 = int(np.ceil(t1 - 1e-9))
    # the windows read the samples as recorded (re-read between samples the noise is smaller,
    # which would move their thresholds); the fitted arrays and every time, the grid from t1
    raw = record.data
    record = _read_earlier(record, i1 - t1)
    i2_override = None if options.t2_s is None else _index(record, options.t2_s, "t2")
    if i2_override is not None and i2_override <= i1 + 4:
        raise RecordError(f"t2 = {options.t2_s!r} s must lie after t1 = {record.time[i1]!r} s")
    i2b, win = _window(record, names[0], base, i1, eps1, options, i_from=i1,
                       override_end=i2_override)
    windows = {names[0]: win}
    ends = {names[0]: i2b}
    for name in names[1:]:
        ends[name], windows[name] = _window(record, name, raw[name], i1, eps1, options, i_from=i2b)
    windows_rel, ends_rel = {}, {}
    for name in names[1:]:
        ends_rel[name], windows_rel[name] = _window(record, f"{name} - {names[0]}", raw[name] - base, i1, eps1,
                                                    options, i_from=i2b)
    rel_raw = {name: record.data[name] - record.data[names[0]] for name in names[1:]}
    i_end = max(list(ends.values()) + list(ends_rel.values()))
    n = i_end - i1 + 1
    acc, vel, disp = (np.empty((len(names), n)) for _ in range(3))
    for lev, name in enumerate(names):
        acc[lev], vel[lev], disp[lev] = _fit(record.data[name], dt, i1, ends[name], n,
                                             options.quiet_s, record.u0_m, record.u_res_m)
    rel_acc_b, rel_vel_b, rel_disp_b = (np.zeros((len(names), n)) for _ in range(3))
    for lev, name in enumerate(names[1:], start=1):
        rel_acc_b[lev], rel_vel_b[lev], rel_disp_b[lev] = _fit(rel_raw[name], dt, i1, ends_rel[name],
                                                               n, options.quiet_s, 0.0, 0.0)
    rel_acc, rel_vel, rel_disp = relative_to_base(acc), relative_to_base(vel), relative_to_base(disp)
    rel_disp_f, rel_disp_bf = np.zeros((len(names), n)), np.zeros((len(names), n))
    for lev in range(1, len(names)):
        rel_disp_f[lev] = filtered_refit(rel_acc[lev], dt, options.lowcut_hz)[2]
        rel_disp_bf[lev] = filtered_refit(rel_acc_b[lev], dt, options.lowcut_hz)[2]
    heights = tuple(options.story_heights_m)
    measured = None if disp_name is None else record.data[disp_name][i1:i_end + 1].copy()
    e2 = None if measured is None else e2_percent(measured[: i2b - i1 + 1], disp[0, : i2b - i1 + 1])
    return ProcessedTest(
        test_id=record.test_id,
        dt=dt,
        time=np.arange(n) * dt,
        t1=float(record.time[i1]),
        t2=float(record.time[i_end]),
        t2_base=float(record.time[i2b]),
        channels=tuple(names),
        windows=windows,
        windows_rel=windows_rel,
        u0=record.u0_m,
        u_res=record.u_res_m,
        raw_acc=np.vstack([record.data[name][i1:i_end + 1] for name in names]),
        acc=acc,
        vel=vel,
        disp=disp,
        rel_acc=rel_acc,
        rel_vel=rel_vel,
        rel_disp=rel_disp,
        rel_acc_b=rel_acc_b,
        rel_vel_b=rel_vel_b,
        rel_disp_b=rel_disp_b,
        rel_disp_filtered=rel_disp_f,
        rel_disp_b_filtered=rel_disp_bf,
        drift=drifts(rel_disp, heights),
        drift_b=drifts(rel_disp_b, heights),
        drift_filtered=drifts(rel_disp_f, heights),
        base_disp_measured=measured,
        e2=e2,
        options=options,
    )
