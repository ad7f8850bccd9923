"""Figures of a processed release test (thesis Figs 2.1–2.20), written as PNG files.

The figures are :class:`matplotlib.figure.Figure` objects made without ``pyplot`` (no backend
is selected or switched); matplotlib is imported only when a figure is made, so that the rest
of hbis never needs it.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hbis.io.records import TestRecord
from hbis.io.units import G
from hbis.reports._figure import new_figure, save
from hbis.signal.baseline import integrate
from hbis.signal.process import ProcessedTest
from hbis.signal.window import ONSET_SMOOTH_S, csa_normalised, csa_rate

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["processed_figures", "plot_processed"]


def _tight(figsize: tuple[float, float]) -> "Figure":
    return new_figure(figsize=figsize, layout="tight")


def processed_figures(record: TestRecord, p: ProcessedTest) -> dict[str, "Figure"]:
    """The standard figures of one processed test, by name (see :func:`plot_processed`)."""
    t = p.time
    out: dict[str, Figure] = {}
    n_lev = len(p.channels)
    fig = _tight((9, 2.2 * n_lev))
    axes = fig.subplots(n_lev, 1, sharex=True, squeeze=False)
    for lev, name in enumerate(p.channels):
        ax = axes[lev, 0]
        ax.plot(t, p.raw_acc[lev] / G, color="tab:red", lw=0.6, label="raw")
        ax.plot(t, p.acc[lev] / G, color="k", lw=0.6, label="adjusted")
        ax.axvline(p.windows[name].td, ls="--", color="0.5")
        ax.set_ylabel(f"{name} (g)")
    axes[0, 0].legend(loc="upper right")
    axes[-1, 0].set_xlabel("time from t1 (s)")
    out["acceleration"] = fig

    fig = _tight((9, 2.2 * n_lev))
    axes = fig.subplots(n_lev, 1, sharex=True, squeeze=False)
    i1 = round((p.t1 - record.time[0]) / p.dt)
    for lev, name in enumerate(p.channels):
        ax = axes[lev, 0]
        raw_v = integrate(record.data[name][i1:i1 + len(t)], p.dt)
        ax.plot(t, raw_v, color="tab:red", lw=0.8, label="∫ raw")
        ax.plot(t, p.vel[lev], color="k", lw=0.8, label="adjusted")
        ax.axvline(p.windows[name].td, ls="--", color="0.5")
        ax.set_ylabel(f"{name} (m/s)")
    axes[0, 0].legend(loc="upper right")
    axes[-1, 0].set_xlabel("time from t1 (s)")
    out["velocity"] = fig

    fig = _tight((9, 6))
    axes = fig.subplots(2, 1, sharex=True)
    if p.base_disp_measured is not None:
        axes[0].plot(t, p.base_disp_measured, color="tab:red", lw=0.8, label="measured")
    axes[0].plot(t, p.disp[0], color="k", lw=0.8, label=f"adjusted (e² = {p.e2:.4f} %)"
                 if p.e2 is not None else "adjusted")
    axes[0].set_ylabel("base displacement (m)")
    axes[0].legend(loc="upper right")
    for lev, name in enumerate(p.channels):
        axes[1].plot(t, p.disp[lev], lw=0.8, label=name)
    axes[1].set_ylabel("displacement (m)")
    axes[1].set_xlabel("time from t1 (s)")
    axes[1].legend(loc="upper right")
    out["displacement"] = fig

    base = record.data[p.channels[0]]
    win = p.windows[p.channels[0]]
    i_pre = round((win.t1 - record.time[0]) / p.dt)
    dev = base - np.median(base[:i_pre])
    csa = csa_normalised(dev, p.dt)
    rate = np.concatenate([csa_rate(dev, p.dt), np.full(round(ONSET_SMOOTH_S / p.dt) - 1, np.nan)])
    span = (record.time >= p.t1 - 2.0) & (record.time <= p.t2 + 2.0)
    fig = _tight((9, 5))
    axes = fig.subplots(2, 1, sharex=True)
    axes[0].plot(record.time[span], csa[span], color="k")
    axes[0].set_ylabel("CSA_n")
    axes[1].semilogy(record.time[span], rate[span], color="k", lw=0.6)
    axes[1].axhline(win.eps1, color="tab:blue", ls=":", label=f"ε1 = {win.eps1:.3g} 1/s")
    axes[1].set_ylabel(f"dCSA_n/dt over {ONSET_SMOOTH_S * 1e3:.0f} ms (1/s)")
    axes[1].set_xlabel("record time (s)")
    for ax in axes:
        ax.axvline(win.t1, color="tab:green", ls="--")
        ax.axvline(win.t2, color="tab:red", ls="--")
        ax.axvspan(*win.trend_interval, color="0.9")
    axes[1].legend(loc="upper right")
    out["csa"] = fig

    floors = range(1, n_lev)
    fig = _tight((9, 10))
    axes = fig.subplots(4, 1, sharex=True)
    for lev in floors:
        name = p.channels[lev]
        line, = axes[0].plot(t, p.rel_acc[lev] / G, lw=0.6, label=name)
        axes[0].plot(t, p.rel_acc_b[lev] / G, lw=0.6, ls="--", color=line.get_color())
        axes[1].plot(t, p.rel_vel[lev], lw=0.8, color=line.get_color())
        axes[1].plot(t, p.rel_vel_b[lev], lw=0.8, ls="--", color=line.get_color())
        axes[2].plot(t, p.rel_disp[lev], lw=0.8, color=line.get_color())
        axes[2].plot(t, p.rel_disp_filtered[lev], lw=0.8, ls=":", color=line.get_color())
        axes[3].plot(t, p.drift[lev - 1], lw=0.8, color=line.get_color(), label=f"story {lev}")
        axes[3].plot(t, p.drift_filtered[lev - 1], lw=0.8, ls=":", color=line.get_color())
    axes[0].set_ylabel("relative acc (g)")
    axes[1].set_ylabel("relative vel (m/s)")
    axes[2].set_ylabel("relative disp (m)")
    axes[3].set_ylabel("drift ratio")
    axes[3].set_xlabel("time from t1 (s)  (solid: Eq 2.11, dashed: raw relative, dotted: low-cut)")
    axes[0].legend(loc="upper right")
    axes[3].legend(loc="upper right")
    out["relative"] = fig
    return out


def plot_processed(record: TestRecord, p: ProcessedTest, folder) -> list[Path]:
    """Write the standard figures of one test into ``folder`` (PNG, 110 dpi); return their paths.

    ``<id>_acceleration.png`` raw vs adjusted absolute accelerations;
    ``<id>_velocity.png`` raw integrated vs adjusted velocities;
    ``<id>_displacement.png`` adjusted vs measured base displacement, floor displacements;
    ``<id>_csa.png`` CSA_n and dCSA_n/dt of the base with the window markers;
    ``<id>_relative.png`` relative accelerations, velocities, displacements (both routes,
    filtered) and drifts.
    """
    folder = Path(folder)
    return [save(fig, folder / f"{p.test_id}_{name}.png", dpi=110)
            for name, fig in processed_figures(record, p).items()]
