"""Figures of the earthquake study (thesis Figs 4.13 and 4.15–4.20) and its report folder.

``*_figure(s)`` functions return :class:`matplotlib.figure.Figure` objects made without
``pyplot`` (no backend is selected or switched, so a notebook keeps its own); ``plot_*``
functions write those figures as PNG files into ``out_dir`` and return their paths;
:func:`write_report` writes the whole ``--report`` folder with its ``index.html``.
matplotlib is imported only when a figure is made, so that importing this module (or the
CLI) costs nothing when no report is asked for.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hbis.io.units import G
from hbis.reports._figure import new_figure, save

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from hbis.earthquake.code import ElasticSpectrum
    from hbis.earthquake.response import RecordHistories, StudyResult
    from hbis.earthquake.scaling import ScalingResult

__all__ = ["record_figures", "study_figure", "scaled_spectra_figure",
           "plot_record", "plot_study", "plot_scaled_spectra", "write_report"]


def _save(fig: "Figure", out_dir: Path, name: str) -> Path:
    return save(fig, out_dir / name, dpi=120, bbox_inches="tight")


def record_figures(hist: "RecordHistories", drift_limit: float) -> dict[str, "Figure"]:
    """Histories of one record, by name: ``accelerations`` (Fig 4.15, g), ``displacements``
    (Fig 4.16, cm), ``drifts`` (Fig 4.17, % against ``drift_limit``, a ratio), ``hysteresis``
    (Fig 4.18: loops of one bearing and one slider, kN vs cm, and the yielding intervals) and
    ``energy`` (Fig 4.19, kN·m)."""
    t = hist.time
    n_levels = hist.u.shape[1]
    level_names = ["base"] + [f"floor {k}" for k in range(1, n_levels)]
    figs: dict[str, Figure] = {}

    fig = new_figure(figsize=(8, 1.6 * (n_levels + 1)))
    axes = fig.subplots(n_levels + 1, 1, sharex=True)
    axes[0].plot(t, hist.ground_acc / G, lw=0.6, color="k")
    axes[0].set_ylabel("ground [g]")
    for k in range(n_levels):
        axes[k + 1].plot(t, hist.a_abs[:, k] / G, lw=0.6)
        axes[k + 1].set_ylabel(f"{level_names[k]} [g]")
    axes[0].set_title(f"{hist.name}: absolute accelerations (Fig 4.15)")
    axes[-1].set_xlabel("time [s]")
    figs["accelerations"] = fig

    fig = new_figure(figsize=(8, 3.5))
    ax = fig.subplots()
    for k in range(n_levels):
        ax.plot(t, 100.0 * hist.u[:, k], lw=0.7, label=level_names[k])
    ax.set(xlabel="time [s]", ylabel="displacement rel. to ground [cm]",
           title=f"{hist.name}: displacements (Fig 4.16)")
    ax.legend(fontsize=8)
    figs["displacements"] = fig

    fig = new_figure(figsize=(8, 3.5))
    ax = fig.subplots()
    for k in range(hist.drift.shape[1]):
        ax.plot(t, 100.0 * hist.drift[:, k], lw=0.7, label=f"story {k + 1}")
    for sign in (1.0, -1.0):
        ax.axhline(sign * 100.0 * drift_limit, color="r", ls="--", lw=0.8)
    ax.set(xlabel="time [s]", ylabel="inter-story drift [%]",
           title=f"{hist.name}: drifts and the {100 * drift_limit:.2f} % limit (Fig 4.17)")
    ax.legend(fontsize=8)
    figs["drifts"] = fig

    fig = new_figure(figsize=(13, 3.8))
    axes = fig.subplots(1, 3)
    axes[0].plot(100.0 * hist.bearing_u, hist.bearing_force, lw=0.6)
    axes[0].set(xlabel="u_b [cm]", ylabel="force [kN]", title="one rubber bearing (Fig 4.18a)")
    axes[1].plot(100.0 * hist.slider_u, hist.slider_force, lw=0.6, color="C1")
    axes[1].set(xlabel="u_b [cm]", ylabel="force [kN]", title="one slider (Fig 4.18b)")
    axes[2].fill_between(t, 0, hist.plastic.astype(float), step="mid", color="C3", alpha=0.6)
    axes[2].set(xlabel="time [s]", ylabel="yielding", yticks=[0, 1], title="elastomer yielding (Fig 4.18c)")
    fig.suptitle(hist.name, y=1.04)
    figs["hysteresis"] = fig

    fig = new_figure(figsize=(8, 3.8))
    ax = fig.subplots()
    for label, values in hist.energy.items():
        ax.plot(t, values, lw=0.9, label=label)
    ax.set(xlabel="time [s]", ylabel="energy [kN·m]", title=f"{hist.name}: energies (Fig 4.19)")
    ax.legend(fontsize=8)
    figs["energy"] = fig
    return figs


def plot_record(hist: "RecordHistories", out_dir: str | Path, drift_limit: float) -> list[Path]:
    """Write the :func:`record_figures` of one record as ``<record>_<figure>.png``; return the paths."""
    out_dir = Path(out_dir)
    return [_save(fig, out_dir, f"{hist.name}_{name}.png") for name, fig in record_figures(hist, drift_limit).items()]


def study_figure(study: "StudyResult", fig: "Figure | None" = None) -> "Figure":
    """Peak demands of every record and their mean (Fig 4.20): floor accelerations (g),
    base displacement against the code demand (cm), drifts against the limit (%).

    Drawn into ``fig`` if given, else into a new 14 × 4.2 in figure; the figure is returned."""
    names = [r.name for r in study.records]
    fig = new_figure(fig, figsize=(14, 4.2))
    axes = fig.subplots(1, 3)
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
    return fig


def plot_study(study: "StudyResult", out_dir: str | Path) -> list[Path]:
    """Write the :func:`study_figure` as ``peak_demands.png``; return ``[path]``."""
    return [_save(study_figure(study), Path(out_dir), "peak_demands.png")]


def scaled_spectra_figure(
    scaling: "ScalingResult", spectrum: "ElasticSpectrum", T_is: float, names, fig: "Figure | None" = None
) -> "Figure":
    """Spectra (PSA in g against the period in s, 5 % damping) of the scaled records, their
    mean, the code spectrum and its 90 % (Fig 4.13); ``T_is`` (s) sets the period axis.

    Drawn into ``fig`` if given, else into a new 8 × 4.5 in figure; the figure is returned."""
    fig = new_figure(fig, figsize=(8, 4.5))
    ax = fig.subplots()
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
    return fig


def plot_scaled_spectra(
    scaling: "ScalingResult", spectrum: "ElasticSpectrum", T_is: float, names, out_dir: str | Path
) -> list[Path]:
    """Write the :func:`scaled_spectra_figure` as ``scaled_spectra.png``; return ``[path]``."""
    return [_save(scaled_spectra_figure(scaling, spectrum, T_is, names), Path(out_dir), "scaled_spectra.png")]


def write_report(out_dir: str | Path, study: "StudyResult", spectrum: "ElasticSpectrum | None", names,
                 summary: dict, command: str | None = None) -> list[Path]:
    """Write the ``--report`` folder of an earthquake study; return the paths written.

    Into ``out_dir``: the figures of every record kept with histories (:func:`plot_record`),
    ``peak_demands.png``, ``scaled_spectra.png`` when the set was scaled (``spectrum`` is then
    the code spectrum, ``names`` the record names in the order of the scaling), ``study.json``
    (``summary``, the JSON object the CLI prints, NaN written as null) and ``index.html``: every
    figure embedded, tables of the peak demands and the study settings, and ``command``, the
    command line that made the report.
    """
    from hbis.io import strict_json
    from hbis.reports.html import Section, write_index

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    sections = []
    study_paths = plot_study(study, out_dir)
    if study.scaling is not None:
        study_paths += plot_scaled_spectra(study.scaling, spectrum, study.T_is, list(names), out_dir)
    settings = {k: v for k, v in summary.items() if k not in ("records", "mean")}
    sections.append(Section("study", figures=study_paths, tables=[
        ("peak demands of every record", summary.get("records", [])),
        ("mean over the records", summary.get("mean", {})),
        ("settings and code demand", settings)]))
    record_paths = []
    for hist in study.histories:
        paths = plot_record(hist, out_dir, study.drift_limit)
        record_paths += paths
        sections.append(Section(f"record {hist.name}", figures=paths))
    json_path = out_dir / "study.json"
    json_path.write_text(strict_json.dumps(summary, indent=2))
    index = write_index(out_dir, "hbis earthquake", command, sections, files=[json_path])
    return study_paths + record_paths + [json_path, index]
