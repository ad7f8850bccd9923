"""Figures of the earthquake study (thesis Figs 4.13 and 4.15–4.20), drawn with matplotlib (Agg).

matplotlib is imported inside each function, with the non-interactive Agg backend, so that
importing this module (or the CLI) costs nothing when no report is asked for.
Every function writes PNG files into ``out_dir`` and returns their paths.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hbis.io.units import G

if TYPE_CHECKING:  # pragma: no cover
    from hbis.earthquake.code import ElasticSpectrum
    from hbis.earthquake.response import RecordHistories, StudyResult
    from hbis.earthquake.scaling import ScalingResult

__all__ = ["plot_record", "plot_study", "plot_scaled_spectra"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out_dir: Path, name: str) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / name
    fig.savefig(path, dpi=120, bbox_inches="tight")
    fig.clf()
    return path


def plot_record(hist: "RecordHistories", out_dir: str | Path, drift_limit: float) -> list[Path]:
    """Histories of one record: Figs 4.15 (accelerations), 4.16 (displacements),
    4.17 (drifts), 4.18 (loops of one bearing and one slider, yielding intervals) and
    4.19 (energies).  Files are named ``<record>_<figure>.png``."""
    plt = _pyplot()
    out_dir = Path(out_dir)
    t = hist.time
    n_levels = hist.u.shape[1]
    level_names = ["base"] + [f"floor {k}" for k in range(1, n_levels)]
    paths = []

    fig, axes = plt.subplots(n_levels + 1, 1, sharex=True, figsize=(8, 1.6 * (n_levels + 1)))
    axes[0].plot(t, hist.ground_acc / G, lw=0.6, color="k")
    axes[0].set_ylabel("ground [g]")
    for k in range(n_levels):
        axes[k + 1].plot(t, hist.a_abs[:, k] / G, lw=0.6)
        axes[k + 1].set_ylabel(f"{level_names[k]} [g]")
    axes[0].set_title(f"{hist.name}: absolute accelerations (Fig 4.15)")
    axes[-1].set_xlabel("time [s]")
    paths.append(_save(fig, out_dir, f"{hist.name}_accelerations.png"))
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 3.5))
    for k in range(n_levels):
        ax.plot(t, 100.0 * hist.u[:, k], lw=0.7, label=level_names[k])
    ax.set(xlabel="time [s]", ylabel="displacement rel. to ground [cm]",
           title=f"{hist.name}: displacements (Fig 4.16)")
    ax.legend(fontsize=8)
    paths.append(_save(fig, out_dir, f"{hist.name}_displacements.png"))
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 3.5))
    for k in range(hist.drift.shape[1]):
        ax.plot(t, 100.0 * hist.drift[:, k], lw=0.7, label=f"story {k + 1}")
    for sign in (1.0, -1.0):
        ax.axhline(sign * 100.0 * drift_limit, color="r", ls="--", lw=0.8)
    ax.set(xlabel="time [s]", ylabel="inter-story drift [%]",
           title=f"{hist.name}: drifts and the {100 * drift_limit:.2f} % limit (Fig 4.17)")
    ax.legend(fontsize=8)
    paths.append(_save(fig, out_dir, f"{hist.name}_drifts.png"))
    plt.close(fig)

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    axes[0].plot(100.0 * hist.bearing_u, hist.bearing_force, lw=0.6)
    axes[0].set(xlabel="u_b [cm]", ylabel="force [kN]", title="one rubber bearing (Fig 4.18a)")
    axes[1].plot(100.0 * hist.slider_u, hist.slider_force, lw=0.6, color="C1")
    axes[1].set(xlabel="u_b [cm]", ylabel="force [kN]", title="one slider (Fig 4.18b)")
    axes[2].fill_between(t, 0, hist.plastic.astype(float), step="mid", color="C3", alpha=0.6)
    axes[2].set(xlabel="time [s]", ylabel="yielding", yticks=[0, 1], title="elastomer yielding (Fig 4.18c)")
    fig.suptitle(hist.name, y=1.04)
    paths.append(_save(fig, out_dir, f"{hist.name}_hysteresis.png"))
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 3.8))
    for label, values in hist.energy.items():
        ax.plot(t, values, lw=0.9, label=label)
    ax.set(xlabel="time [s]", ylabel="energy [kN·m]", title=f"{hist.name}: energies (Fig 4.19)")
    ax.legend(fontsize=8)
    paths.append(_save(fig, out_dir, f"{hist.name}_energy.png"))
    plt.close(fig)
    return paths


def plot_study(study: "StudyResult", out_dir: str | Path) -> list[Path]:
    """Peak demands of every record and their mean (Fig 4.20): floor accelerations,
    base displacement against the code demand, drifts against the limit."""
    plt = _pyplot()
    out_dir = Path(out_dir)
    names = [r.name for r in study.records]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    for r in study.records:
        levels = np.arange(len(r.peak_floor_acceleration_g))
        axes[0].plot(r.peak_floor_acceleration_g, levels, marker="o", lw=0.8, label=r.name)
        axes[2].plot(100.0 * np.asarray(r.peak_drift), np.arange(1, len(r.peak_drift) + 1), marker="o", lw=0.8)
    mean = study.mean
    axes[0].plot(mean["peak_floor_acceleration_g"], np.arange(len(mean["peak_floor_acceleration_g"])),
                 "k-", lw=2.2, marker="s", label="mean")
    axes[0].set(xlabel="peak absolute acceleration [g]", ylabel="level (0 = base)", title="(a) accelerations",
                yticks=np.arange(len(mean["peak_floor_acceleration_g"])))
    axes[0].legend(fontsize=7)
    x = np.arange(len(names))
    axes[1].bar(x, [100.0 * r.peak_base_displacement_m for r in study.records], color="C0")
    axes[1].axhline(100.0 * mean["peak_base_displacement_m"], color="k", lw=2, label="mean")
    if study.code_demand_m is not None:
        axes[1].axhline(100.0 * study.code_demand_m, color="r", ls="--", lw=1.5, label="code demand (Eq 4.41)")
    axes[1].set_xticks(x, names, rotation=60, ha="right", fontsize=7)
    axes[1].set(ylabel="peak base displacement [cm]", title="(b) base displacement")
    axes[1].legend(fontsize=7)
    axes[2].plot(100.0 * np.asarray(mean["peak_drift"]), np.arange(1, len(mean["peak_drift"]) + 1),
                 "k-", lw=2.2, marker="s")
    axes[2].axvline(100.0 * study.drift_limit, color="r", ls="--", lw=1.5)
    axes[2].set(xlabel="peak inter-story drift [%]", ylabel="story", title="(c) drifts",
                yticks=np.arange(1, len(mean["peak_drift"]) + 1))
    paths = [_save(fig, out_dir, "peak_demands.png")]
    plt.close(fig)
    return paths


def plot_scaled_spectra(
    scaling: "ScalingResult", spectrum: "ElasticSpectrum", T_is: float, names, out_dir: str | Path
) -> list[Path]:
    """Spectra of the scaled records, their mean, the code spectrum and its 90 % (Fig 4.13)."""
    plt = _pyplot()
    out_dir = Path(out_dir)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    T = scaling.periods
    for name, psa in zip(names, scaling.record_psa):
        ax.plot(T, psa / G, lw=0.6, alpha=0.7, label=name)
    ax.plot(T, scaling.mean_psa / G, "k-", lw=2.0, label="mean")
    T_code = np.linspace(0.0, max(4.0, 1.5 * T_is), 400)
    ax.plot(T_code, spectrum.psa(T_code) / G, "r-", lw=1.8, label="code spectrum")
    ax.plot(T, (1.0 - scaling.tolerance) * scaling.code_psa / G, "r--", lw=1.0,
            label=f"{100 * (1 - scaling.tolerance):.0f} % of code")
    for x in (T[0], T[-1]):
        ax.axvline(x, color="grey", ls=":", lw=1.0)
    ax.set(xlabel="period [s]", ylabel="PSA [g] (5 %)", title=f"scaled set ({scaling.rule} rule), Fig 4.13")
    ax.legend(fontsize=7, ncol=2)
    paths = [_save(fig, out_dir, "scaled_spectra.png")]
    plt.close(fig)
    return paths
