"""Tables and figures of an identification (``hbis identify --report DIR``).

Per test and stage, into DIR:

* ``<id>_<stage>.json`` — the JSON object the CLI prints; ``<id>_<stage>.md`` — parameter and
  error tables;
* isolation: experimental vs identified displacement / velocity / acceleration of every level,
  hysteresis loops of rubber and sliders, energy histories, fitness profiles (μN/m–ζ map and
  one-parameter slices);
* superstructure: relative velocity / acceleration / displacement per floor, mode shapes,
  modal input energies (Eq 3.20);
* synthesis: the full model against every channel, hysteresis and energies of the 4-DOF model;
* ``index.html`` — one self-contained page with every figure and table of the folder and the
  command line that made it.

The figures are :class:`matplotlib.figure.Figure` objects made without ``pyplot`` (no backend is
selected or switched); each figure function saves its PNG and returns the figure. matplotlib is
imported only when a figure is made.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from hbis.identify.datasets import ProcessedRecord, isolation_data, superstructure_data
from hbis.identify.stage1 import IsolationFitness, fitness_profile, isolation_building
from hbis.identify.stage2 import energies, relative_response
from hbis.engine import Release, simulate_model
from hbis.engine.batch import simulate_release
from hbis.io.units import G
from hbis.reports._figure import new_figure, save

__all__ = ["write_report", "write_index"]


def _levels(channels) -> list[str]:
    return [f"{name} (level {k})" for k, name in enumerate(channels)]


def _compare(path: Path, t: np.ndarray, rows: list[tuple[str, np.ndarray, np.ndarray, str]], labels: list[str],
             title: str):
    """One column per quantity, one row per channel: measured (grey) vs model (red); saved to
    ``path``, returned."""
    n_ch = len(labels)
    fig = new_figure(figsize=(5 * len(rows), 2.2 * n_ch), layout="constrained")
    ax = fig.subplots(n_ch, len(rows), squeeze=False, sharex=True)
    for j, (name, meas, model, unit) in enumerate(rows):
        for i in range(n_ch):
            ax[i, j].plot(t, meas[i], color="0.5", lw=1.0, label="experimental")
            ax[i, j].plot(t, model[min(i, model.shape[0] - 1)], color="tab:red", lw=0.9, label="identified")
            ax[i, j].set_ylabel(f"{name} ({unit})")
            ax[i, j].set_title(labels[i], fontsize=8)
        ax[-1, j].set_xlabel("time from t1 (s)")
    ax[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    save(fig, path, dpi=110)
    return fig


def _hysteresis_energy(prefix: Path, res, title: str):
    """Hysteresis of rubber and sliders and the energy histories of ``res``; saved as
    ``<prefix>_hysteresis_energy.png``, returned."""
    fig = new_figure(figsize=(15, 4), layout="constrained")
    ax = fig.subplots(1, 3)
    ub = res.u[:, 0] * 1e3
    ax[0].plot(ub, res.F_e.sum(axis=1), lw=1)
    ax[0].set(xlabel="base displacement (mm)", ylabel="force (kN)", title="rubber bearings (all)")
    ax[1].plot(ub, res.F_f.sum(axis=1), lw=1, color="tab:orange")
    ax[1].set(xlabel="base displacement (mm)", ylabel="force (kN)", title="sliders")
    e = res.energy
    for name, y in (("kinetic", e.kinetic), ("strain (superstructure)", e.strain_superstructure),
                    ("strain (rubber)", e.strain_rubber), ("viscous", e.viscous),
                    ("rubber dissipation", e.plastic_rubber), ("friction", e.friction), ("input", e.input)):
        if np.any(y):
            ax[2].plot(res.time, y, label=name, lw=1)
    ax[2].set(xlabel="time from the release (s)", ylabel="energy (kN·m)", title="energy histories (Eq 4.37)")
    ax[2].legend(fontsize=7)
    fig.suptitle(title)
    save(fig, f"{prefix}_hysteresis_energy.png", dpi=110)
    return fig


def _engine_run(building, d, ramp_s: float):
    """The whole engine run of a release test (forces and energies for the hysteresis figure),
    from the start of the release ramp over the record's length."""
    return simulate_model(building, Release(d.u0, ramp_s), d.dt, (d.disp.shape[1] + 1) * d.dt + ramp_s)


def _isolation(out_dir: Path, pr: ProcessedRecord, ident, ramp_s: float) -> list:
    """Stage-1 figures (response, hysteresis and energies, fitness profiles); saved, returned."""
    d = isolation_data(pr)
    p = ident.parameters
    m = p.m if p.m is not None else 1.0
    building = isolation_building(m, p.k0_m * m, p.k1_m * m, p.Q_m * m, p.muN_m * m, p.zeta,
                                  superstructure=ident.superstructure)
    n = d.disp.shape[1]
    sim = simulate_release([building], Release(d.u0, ramp_s), d.dt, n)
    t = np.arange(n) * d.dt
    prefix = out_dir / f"{d.test_id}_isolation"
    figs = [_compare(
        Path(f"{prefix}_response.png"), t,
        [("displacement", d.disp * 1e3, sim.u[0] * 1e3, "mm"), ("velocity", d.vel, sim.v[0], "m/s"),
         ("acceleration", d.acc / G, sim.a_abs[0] / G, "g")],
        _levels(d.channels), f"test {d.test_id}: {ident.model} stage-1 model vs records")]
    figs.append(_hysteresis_energy(prefix, _engine_run(building, d, ramp_s),
                                   f"test {d.test_id}: identified isolation system"
                                   + ("" if p.m is not None else " (per unit mass: m not identifiable)")))
    fitness = IsolationFitness(d.disp, d.vel, d.dt, d.u0, ramp_s, superstructure=ident.superstructure)
    space = ident.identification.space
    x = np.asarray(ident.identification.best_x)
    fig = new_figure(figsize=(11, 4.2), layout="constrained")
    ax = fig.subplots(1, 2)
    g1, g2, F = fitness_profile(fitness, space, x, ("muN/m", "zeta"), rel_span=0.1, n=9)
    cs = ax[0].contourf(g1, g2 * 100, np.log10(F.T), levels=20)
    fig.colorbar(cs, ax=ax[0], label="log10 fitness (Eq 3.6)")
    ax[0].plot(x[3], x[4] * 100, "r+", ms=12)
    ax[0].set(xlabel="μN/m (m/s²)", ylabel="ζ (%)", title="μ trades against ζ")
    for name in space.names:
        grid, f = fitness_profile(fitness, space, x, (name,), rel_span=0.05, n=9)
        i = space.index(name)
        ax[1].plot((grid - x[i]) / space.span[i], f, label=name, marker=".")
    ax[1].set(xlabel="offset from the optimum (fraction of the bound range)", ylabel="fitness (Eq 3.6)",
              title="one-parameter slices")
    ax[1].legend(fontsize=8)
    save(fig, f"{prefix}_profiles.png", dpi=110)
    return figs + [fig]


def _superstructure(out_dir: Path, pr: ProcessedRecord, ident) -> list:
    """Stage-2 figures (relative response, mode shapes and energies); saved, returned."""
    d = superstructure_data(pr)
    model = ident.model
    resp = relative_response(model, d.base_acc, d.dt)
    t = np.arange(d.base_acc.size) * d.dt
    prefix = out_dir / f"{d.test_id}_superstructure"
    labels = _levels(pr.processed.channels)[1:]
    response = _compare(
        Path(f"{prefix}_response.png"), t,
        [("rel. displacement", d.rel_disp * 1e3, resp.u * 1e3, "mm"), ("rel. velocity", d.rel_vel, resp.v, "m/s"),
         ("rel. acceleration", d.rel_acc / G, resp.a / G, "g")],
        labels, f"test {d.test_id}: fixed-base superstructure (Eq 3.13) driven by the base acceleration")
    fig = new_figure(figsize=(11, 4.5), layout="constrained")
    ax = fig.subplots(1, 2)
    levels = np.arange(model.n_floors + 1)
    for k in range(model.n_floors):
        ax[0].plot(np.r_[0.0, model.modes[:, k]], levels, marker="o",
                   label=f"mode {k + 1}: {model.frequencies_hz[k]:.2f} Hz, ζ {100 * model.damping[k]:.2f} %")
    ax[0].axvline(0, color="0.7", lw=0.8)
    ax[0].set(xlabel="mode shape (roof = 1)", ylabel="level", title="mode shapes", yticks=levels)
    ax[0].legend(fontsize=8)
    E = energies(model, resp, d.base_acc)
    ax[1].plot(t, E.input, label="input E_I", color="k")
    for k in range(model.n_floors):
        ax[1].plot(t, E.modal_input[k], label=f"mode {k + 1} E_{k + 1}")
    ax[1].plot(t, E.kinetic + E.strain, label="E_K + E_S", ls="--")
    ax[1].plot(t, E.damped, label="E_D", ls=":")
    ax[1].set(xlabel="time from t1 (s)", ylabel="energy (kN·m)", title="energies (Eqs 3.19–3.20)")
    ax[1].legend(fontsize=8)
    save(fig, f"{prefix}_modes_energy.png", dpi=110)
    return [response, fig]


def _synthesis(out_dir: Path, pr: ProcessedRecord, syn, ramp_s: float) -> list:
    """Figures of the synthesized full model (response, hysteresis and energies); saved, returned."""
    d = isolation_data(pr)
    r = syn.response
    t = np.arange(d.disp.shape[1]) * d.dt
    prefix = out_dir / f"{d.test_id}_synthesis"
    response = _compare(
        Path(f"{prefix}_response.png"), t,
        [("displacement", d.disp * 1e3, r.u[0] * 1e3, "mm"), ("velocity", d.vel, r.v[0], "m/s"),
         ("acceleration", d.acc / G, r.a_abs[0] / G, "g")],
        _levels(d.channels), f"test {d.test_id}: synthesized full model (λ = {syn.lam:.4f}) vs records")
    return [response, _hysteresis_energy(prefix, _engine_run(syn.building, d, ramp_s),
                                         f"test {d.test_id}: synthesized full model")]


def _blocks(stage: str, out: dict) -> list[tuple[str, dict, dict]]:
    """The parameter and error tables of one summary, as ``(title, mapping, units)``."""
    blocks: list[tuple[str, dict, dict]] = []

    def block(title: str, mapping: dict, units: dict | None = None) -> None:
        blocks.append((title, mapping, units or {}))

    s1 = out if stage == "isolation" else out.get("isolation")
    s2 = out if stage == "superstructure" else out.get("superstructure")
    if s1 is not None:
        block("isolation parameters", s1["parameters"], s1.get("units"))
        block("isolation fit", {"error": s1["error"], "repeat": s1["repeat"], "on_bound": s1["on_bound"],
                                "weak_directions": s1["weak_directions"], "nrmse_disp %": s1["nrmse_disp"],
                                "nrmse_vel %": s1["nrmse_vel"], "evaluations/s": s1["evaluations_per_s"]})
        if s1["derived"] is not None:
            block("Table 3.4 quantities", s1["derived"], s1.get("derived_units"))
    if s2 is not None:
        block("superstructure parameters", s2["parameters"], s2.get("units"))
        block("superstructure fit", {"error": s2["error"], "repeat": s2["repeat"], "on_bound": s2["on_bound"],
                                     "nrmse_vel %": s2["nrmse_vel"], "nrmse_acc %": s2["nrmse_acc"]})
    if stage == "synthesis":
        block("synthesis", {"lambda": out["parameters"]["lambda"], "base_mass": out["parameters"]["base_mass"],
                            "error": out["error"], **{f"nrmse {k} %": v for k, v in out["nrmse"].items()}})
    return blocks


def _table(path: Path, stage: str, out: dict) -> None:
    lines = [f"# test {out['test_id']} — {stage}", ""]
    for title, mapping, _ in _blocks(stage, out):
        lines.extend([f"## {title}", "", "| quantity | value |", "|---|---|"])
        for k, v in mapping.items():
            lines.append(f"| {k} | {json.dumps(v) if not isinstance(v, float) else format(v, '.6g')} |")
        lines.append("")
    path.write_text("\n".join(lines))


_STAGES = ("isolation", "superstructure", "synthesis")
_KINDS = ("response", "hysteresis_energy", "profiles", "modes_energy")
_SUMMARY = re.compile(r"^(?P<test>.+)_(?P<stage>isolation|superstructure|synthesis)\.json$")


def _with_units(mapping: dict, units: dict) -> dict | list[dict]:
    """``mapping`` as rows of quantity, value and unit when units are known, else unchanged."""
    if not any(k in units for k in mapping):
        return mapping
    return [{"quantity": k, "value": v, "unit": units.get(k, "")} for k, v in mapping.items()]


def write_index(out_dir, command: str | None = None) -> Path:
    """Write ``out_dir/index.html``: one section per test whose summary ``<id>_<stage>.json`` is in
    the folder, with its parameter and error tables and every figure ``<id>_<stage>_<kind>.png``
    embedded, and ``command``, the command line that made the report. The page covers every
    identification in the folder, so that several tests written one after the other share it."""
    from hbis.reports.html import Section
    from hbis.reports.html import write_index as write_page

    out = Path(out_dir)
    found: dict[str, dict[str, Path]] = {}
    for path in sorted(out.glob("*.json")):
        m = _SUMMARY.match(path.name)
        if m:
            found.setdefault(m["test"], {})[m["stage"]] = path
    sections, files = [], []
    for test in sorted(found):
        tables = []
        for stage in _STAGES:
            if stage in found[test]:
                summary = json.loads(found[test][stage].read_text())
                tables += [(f"{stage} — {title}" if len(found[test]) > 1 else title, _with_units(mapping, units))
                           for title, mapping, units in _blocks(stage, summary)]
                files += [p for p in (found[test][stage], found[test][stage].with_suffix(".md")) if p.exists()]
        model = out / f"{test}_model.toml"
        if model.exists():
            files.append(model)
        figures = [p for stage in _STAGES for kind in _KINDS if (p := out / f"{test}_{stage}_{kind}.png").exists()]
        sections.append(Section(f"test {test}", tables=tables, figures=figures))
    return write_page(out, "hbis identify", command, sections, files=files)


def write_report(out_dir, stage: str, pr: ProcessedRecord, results: tuple, summary: dict,
                 ramp_s: float = 0.02, command: str | None = None) -> Path:
    """Write the tables and figures of one test's identification into ``out_dir`` and (re)write
    its ``index.html`` (:func:`write_index`); return ``out_dir``.

    Parameters
    ----------
    out_dir : path
    stage : {"isolation", "superstructure", "synthesis"}
    pr : ProcessedRecord
    results : tuple
        ``(IsolationIdentification,)``, ``(SuperstructureIdentification,)`` or
        ``(IsolationIdentification, SuperstructureIdentification, Synthesis)``.
    summary : dict
        The JSON object of the CLI (with ``test_id``).
    ramp_s : float
        Release ramp of the simulations (s).
    command : str, optional
        The command line that made the report, shown on ``index.html``.
    """
    from hbis.io import strict_json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    prefix = out / f"{pr.test_id}_{stage}"
    Path(f"{prefix}.json").write_text(strict_json.dumps(summary, indent=2))
    _table(Path(f"{prefix}.md"), stage, summary)
    if stage in ("isolation", "synthesis"):
        _isolation(out, pr, results[0], ramp_s)
    if stage == "superstructure":
        _superstructure(out, pr, results[0])
    if stage == "synthesis":
        _superstructure(out, pr, results[1])
        _synthesis(out, pr, results[2], ramp_s)
    write_index(out, command)
    return out
