"""Tables and figures of an identification (``hbis identify --report DIR``).

Per test and stage, into DIR:

* ``<id>_<stage>.json`` — the JSON object the CLI prints; ``<id>_<stage>.md`` — parameter and
  error tables;
* isolation: experimental vs identified displacement / velocity / acceleration of every level,
  hysteresis loops of rubber and sliders, energy histories, fitness profiles (μN/m–ζ map and
  one-parameter slices);
* superstructure: relative velocity / acceleration / displacement per floor, mode shapes,
  modal input energies (Eq 3.20);
* synthesis: the full model against every channel, hysteresis and energies of the 4-DOF model.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hbis.identify.datasets import ProcessedRecord, isolation_data, superstructure_data
from hbis.identify.stage1 import IsolationFitness, fitness_profile, isolation_building
from hbis.identify.stage2 import energies, relative_response
from hbis.identify.synthesis import simulate_release
from hbis.io.units import G

__all__ = ["write_report"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _levels(channels) -> list[str]:
    return [f"{name} (level {k})" for k, name in enumerate(channels)]


def _compare(path: Path, t: np.ndarray, rows: list[tuple[str, np.ndarray, np.ndarray, str]], labels: list[str],
             title: str) -> None:
    """One column per quantity, one row per channel: measured (grey) vs model (red)."""
    plt = _plt()
    n_ch = len(labels)
    fig, ax = plt.subplots(n_ch, len(rows), figsize=(5 * len(rows), 2.2 * n_ch), squeeze=False,
                           constrained_layout=True, sharex=True)
    for j, (name, meas, model, unit) in enumerate(rows):
        for i in range(n_ch):
            ax[i, j].plot(t, meas[i], color="0.5", lw=1.0, label="experimental")
            ax[i, j].plot(t, model[min(i, model.shape[0] - 1)], color="tab:red", lw=0.9, label="identified")
            ax[i, j].set_ylabel(f"{name} ({unit})")
            ax[i, j].set_title(labels[i], fontsize=8)
        ax[-1, j].set_xlabel("time from t1 (s)")
    ax[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _hysteresis_energy(prefix: Path, res, title: str) -> None:
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(15, 4), constrained_layout=True)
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
    fig.savefig(f"{prefix}_hysteresis_energy.png", dpi=110)
    plt.close(fig)


def _isolation(out_dir: Path, pr: ProcessedRecord, ident, ramp_s: float) -> None:
    d = isolation_data(pr)
    p = ident.parameters
    m = p.m if p.m is not None else 1.0
    building = isolation_building(m, p.k0_m * m, p.k1_m * m, p.Q_m * m, p.muN_m * m, p.zeta,
                                  superstructure=ident.superstructure)
    n = d.disp.shape[1]
    sim = simulate_release(building, p, d.u0, d.dt, n, ramp_s)
    t = np.arange(n) * d.dt
    prefix = out_dir / f"{d.test_id}_isolation"
    _compare(Path(f"{prefix}_response.png"), t,
             [("displacement", d.disp * 1e3, sim.disp * 1e3, "mm"), ("velocity", d.vel, sim.vel, "m/s"),
              ("acceleration", d.acc / G, sim.acc / G, "g")],
             _levels(d.channels), f"test {d.test_id}: {ident.model} stage-1 model vs records")
    _hysteresis_energy(prefix, sim.result, f"test {d.test_id}: identified isolation system"
                       + ("" if p.m is not None else " (per unit mass: m not identifiable)"))
    fitness = IsolationFitness(d.disp, d.vel, d.dt, d.u0, ramp_s, superstructure=ident.superstructure)
    space = ident.identification.space
    x = np.asarray(ident.identification.best_x)
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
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
    fig.savefig(f"{prefix}_profiles.png", dpi=110)
    plt.close(fig)


def _superstructure(out_dir: Path, pr: ProcessedRecord, ident) -> None:
    d = superstructure_data(pr)
    model = ident.model
    resp = relative_response(model, d.base_acc, d.dt)
    t = np.arange(d.base_acc.size) * d.dt
    prefix = out_dir / f"{d.test_id}_superstructure"
    labels = _levels(pr.processed.channels)[1:]
    _compare(Path(f"{prefix}_response.png"), t,
             [("rel. displacement", d.rel_disp * 1e3, resp.u * 1e3, "mm"), ("rel. velocity", d.rel_vel, resp.v, "m/s"),
              ("rel. acceleration", d.rel_acc / G, resp.a / G, "g")],
             labels, f"test {d.test_id}: fixed-base superstructure (Eq 3.13) driven by the base acceleration")
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5), constrained_layout=True)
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
    fig.savefig(f"{prefix}_modes_energy.png", dpi=110)
    plt.close(fig)


def _synthesis(out_dir: Path, pr: ProcessedRecord, syn) -> None:
    d = isolation_data(pr)
    r = syn.response
    t = np.arange(d.disp.shape[1]) * d.dt
    prefix = out_dir / f"{d.test_id}_synthesis"
    _compare(Path(f"{prefix}_response.png"), t,
             [("displacement", d.disp * 1e3, r.disp * 1e3, "mm"), ("velocity", d.vel, r.vel, "m/s"),
              ("acceleration", d.acc / G, r.acc / G, "g")],
             _levels(d.channels), f"test {d.test_id}: synthesized full model (λ = {syn.lam:.4f}) vs records")
    _hysteresis_energy(prefix, r.result, f"test {d.test_id}: synthesized full model")


def _table(path: Path, stage: str, out: dict) -> None:
    lines = [f"# test {out['test_id']} — {stage}", ""]

    def block(title: str, mapping: dict) -> None:
        lines.extend([f"## {title}", "", "| quantity | value |", "|---|---|"])
        for k, v in mapping.items():
            lines.append(f"| {k} | {json.dumps(v) if not isinstance(v, float) else format(v, '.6g')} |")
        lines.append("")

    s1 = out if stage == "isolation" else out.get("isolation")
    s2 = out if stage == "superstructure" else out.get("superstructure")
    if s1 is not None:
        block("isolation parameters", s1["parameters"])
        block("isolation fit", {"error": s1["error"], "repeat": s1["repeat"], "on_bound": s1["on_bound"],
                                "weak_directions": s1["weak_directions"], "nrmse_disp %": s1["nrmse_disp"],
                                "nrmse_vel %": s1["nrmse_vel"], "evaluations/s": s1["evaluations_per_s"]})
        if s1["derived"] is not None:
            block("Table 3.4 quantities", s1["derived"])
    if s2 is not None:
        block("superstructure parameters", s2["parameters"])
        block("superstructure fit", {"error": s2["error"], "repeat": s2["repeat"], "on_bound": s2["on_bound"],
                                     "nrmse_vel %": s2["nrmse_vel"], "nrmse_acc %": s2["nrmse_acc"]})
    if stage == "synthesis":
        block("synthesis", {"lambda": out["parameters"]["lambda"], "base_mass": out["parameters"]["base_mass"],
                            "error": out["error"], **{f"nrmse {k} %": v for k, v in out["nrmse"].items()}})
    path.write_text("\n".join(lines))


def write_report(out_dir, stage: str, pr: ProcessedRecord, results: tuple, summary: dict,
                 ramp_s: float = 0.02) -> Path:
    """Write the tables and figures of one test's identification into ``out_dir``.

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
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    prefix = out / f"{pr.test_id}_{stage}"
    Path(f"{prefix}.json").write_text(json.dumps(summary, indent=2))
    _table(Path(f"{prefix}.md"), stage, summary)
    if stage in ("isolation", "synthesis"):
        _isolation(out, pr, results[0], ramp_s)
    if stage == "superstructure":
        _superstructure(out, pr, results[0])
    if stage == "synthesis":
        _superstructure(out, pr, results[1])
        _synthesis(out, pr, results[2])
    return out
