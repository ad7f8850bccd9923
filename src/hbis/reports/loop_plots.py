"""Figures and report of the loop on a device-test dataset (``hbis diagnose --report DIR``).

* ``diagnostic.png`` — the plots that point to the effect: force vs stroke and force vs velocity of
  the training tests, and the base (Coulomb) residual binned against the distance and the time since
  the last reversal, the velocity and the stroke, with η² (how much each variable explains);
* ``residuals.png`` — residual of the base and of the final model over time and its spectrum,
  training and validation;
* ``validation.png`` — measured and modelled force of every validation test, against time and stroke;
* ``report.md`` — the effects with their identified parameters and physical meaning, the error table,
  the baselines and every candidate's decision;
* ``index.html`` — one self-contained page with the figures embedded, the same tables and the command
  line that made the report.

For a release-test dataset (the building-level loop) :func:`write_release_report` writes
``diagnosis.json`` and an ``index.html`` of its tables.

The figures are :class:`matplotlib.figure.Figure` objects made without ``pyplot`` (no backend is
selected or switched), returned by the ``*_figure`` functions. matplotlib and the loop's modules
(whose optimiser pulls in ``matplotlib.pyplot``) are imported only when a figure is made.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hbis.reports._figure import new_figure, save

if TYPE_CHECKING:  # pragma: no cover
    from hbis.loop.diagnose import DeviceCase, Diagnosis, Fit

__all__ = ["diagnostic_figure", "residuals_figure", "validation_figure", "write_device_report",
           "write_release_report"]


def _force(fit: Fit, case: DeviceCase, state: dict | None = None) -> np.ndarray:
    x = {n: np.array([v]) for n, v in {**fit.params, **(state or {})}.items()}
    return fit.model.simulate(x, case.inp)[0]


def diagnostic_figure(d: Diagnosis, train: list[DeviceCase], fig=None):
    """Force vs stroke and vs velocity of the training tests, and the base model's residual (kN)
    binned against the distance and time since the last reversal, the velocity and the stroke,
    per direction of motion, with η²; drawn into ``fig`` (else a new 16 × 9 in figure), returned."""
    fig = new_figure(fig, figsize=(16, 9), layout="tight")
    from hbis.loop.diagnose import force_residual
    from hbis.loop.residuals import binned_residual, reversal_state

    ax = fig.subplots(2, 3)
    r = np.concatenate([force_residual(d.base.model, d.base.params, c) for c in train])
    states = [reversal_state(c.inp.u, c.inp.dt) for c in train]
    var = {
        "distance since reversal [mm]": np.concatenate([s.distance_since for s in states]) * 1e3,
        "time since reversal [s]": np.concatenate([s.time_since for s in states]),
        "velocity [mm/s]": np.concatenate([s.v for s in states]) * 1e3,
        "stroke [mm]": np.concatenate([s.u for s in states]) * 1e3,
    }
    for c in train:
        ax[0, 0].plot(c.inp.u * 1e3, c.force, lw=0.3)
        ax[0, 1].plot(np.gradient(c.inp.u, c.inp.dt) * 1e3, c.force, ",")
    ax[0, 0].set(xlabel="stroke [mm]", ylabel="force [kN]", title="training tests: force vs stroke")
    ax[0, 1].set(xlabel="velocity [mm/s]", ylabel="force [kN]", title="force vs velocity")
    direction = np.concatenate([s.direction for s in states])
    for a, (name, x) in zip((ax[0, 2], ax[1, 0], ax[1, 1], ax[1, 2]), var.items()):
        for sgn, colour in ((1, "C0"), (-1, "C3")):
            m = direction == sgn
            b = binned_residual(name, x[m], r[m] * sgn)
            mid = 0.5 * (b.edges[1:] + b.edges[:-1])
            a.errorbar(mid, b.mean, b.std, color=colour, fmt="o-", ms=3, lw=1,
                       label=f"moving {'+' if sgn > 0 else '−'} (η² = {b.explained:.2f})")
        a.set(xlabel=name, ylabel="direction × residual [kN]", title=f"{d.base.model.label()} residual")
        a.axhline(0, color="k", lw=0.5)
        a.legend(fontsize=8)
    return fig


def residuals_figure(d: Diagnosis, train: list[DeviceCase], validate: list[DeviceCase], fig=None):
    """Residual (kN) of the base and of the final model over time and its spectrum (kN²/Hz), one
    row per test; drawn into ``fig`` (else a new figure 16 in wide), returned."""
    cases = train + validate
    fig = new_figure(fig, figsize=(16, 2.2 * len(cases)), layout="tight")
    from hbis.loop.residuals import residual_spectrum

    ax = fig.subplots(len(cases), 2, squeeze=False, gridspec_kw={"width_ratios": (3, 1)})
    label = d.final.model.label()
    for a, c in zip(ax, cases):
        t = np.arange(c.inp.n) * c.inp.dt
        state = d.validate_states.get(label, {}).get(c.name)
        for fit, st in ((d.base, None), (d.final, state)):
            r = c.force - _force(fit, c, st)
            a[0].plot(t, r, lw=0.4, label=fit.model.label())
            a[1].semilogy(*residual_spectrum(r, c.inp.dt), lw=0.6)
        a[0].set_ylabel("residual [kN]")
        a[0].set_title(f"{c.name} ({'validation' if c in validate else 'training'})", fontsize=9)
        a[0].legend(fontsize=7, loc="upper right")
        a[1].set_xlim(0, 20)
        a[1].set_ylabel("PSD [kN²/Hz]")
    ax[-1, 0].set_xlabel("time [s]")
    ax[-1, 1].set_xlabel("frequency [Hz]")
    return fig


def validation_figure(d: Diagnosis, validate: list[DeviceCase], fig=None):
    """Measured and modelled force (kN) of every validation test against time and stroke; drawn
    into ``fig`` (else a new figure 15 in wide), returned."""
    fig = new_figure(fig, figsize=(15, 4 * len(validate)), layout="tight")
    ax = fig.subplots(len(validate), 2, squeeze=False)
    label = d.final.model.label()
    for row, c in zip(ax, validate):
        t = np.arange(c.inp.n) * c.inp.dt
        F = _force(d.final, c, d.validate_states.get(label, {}).get(c.name))
        row[0].plot(t, c.force, lw=0.5, label="measured")
        row[0].plot(t, F, lw=0.5, label=label)
        row[0].set(xlabel="time [s]", ylabel="force [kN]", title=c.name)
        row[0].legend(fontsize=8)
        row[1].plot(c.inp.u * 1e3, c.force, lw=0.4, label="measured")
        row[1].plot(c.inp.u * 1e3, F, lw=0.4, label=label)
        row[1].set(xlabel="stroke [mm]", ylabel="force [kN]")
    return fig


def _pct(v) -> str:
    return "—" if v is None else f"{v:.1f}"


def _markdown(out: dict) -> str:
    lines = [f"# hbis diagnose: {out['model']}", "",
             f"Training tests: {', '.join(out['train'])}  ", f"Validation tests: {', '.join(out['validate']) or '—'}", "",
             "## Effects found", ""]
    for e in out["effects"]:
        lines.append(f"- **{e['name']}** ({e.get('family', '')}) — {e['description']}")
        for n, p in e["parameters"].items():
            lines.append(f"  - `{n}` = {p['value']:.4g} {p['unit']} — {p['meaning']}")
    if out.get("model_selection"):
        lines += ["", f"Model selection: {out['model_selection']}."]
    lines += ["", "## Errors (NRMSE of the force, %)", "",
              "| model | train | leave-one-record-out | held-out |", "|---|---|---|---|"]
    lines.append(f"| before: {out['base']['name']} | {_pct(out['error_before'])} | {_pct(out.get('cv_error_before'))} "
                 f"| {_pct(out['heldout_error_before'])} |")
    lines.append(f"| after: {out['model']} | {_pct(out['error_after'])} | {_pct(out.get('cv_error_after'))} "
                 f"| {_pct(out['heldout_error_after'])} |")
    lines.append(f"| after, validation started unloaded | | | {_pct(out['heldout_error_after_unloaded_start'])} |")
    lines.append(f"| after, samples after the state window only | | | "
                 f"{_pct(out['heldout_error_after_excluding_state_window'])} |")
    for b in out.get("baselines", []):
        lines.append(f"| baseline {b['model']} | {_pct(b['error'])} | {_pct(b.get('cv_error'))} "
                     f"| {_pct(b['heldout_error'])} (unloaded start {_pct(b['heldout_error_unloaded_start'])}) |")
    if "measured_input_model" in out:
        m = out["measured_input_model"]
        lines.append(f"| uses measured inputs {', '.join(m['uses_measured_inputs'])}: {m['model']} "
                     f"| {_pct(m['error'])} | | {_pct(m['heldout_error'])} |")
    lines += ["", f"Initial state: {out['initial_state']['method']}; estimated {out['initial_state']['estimated']}.",
              "", "## Candidates", "", "| round | candidate | family | probe score | decision |", "|---|---|---|---|---|"]
    for c in out["candidates"]:
        score = "—" if c["score"] is None else f"{c['score']:.3f}"
        lines.append(f"| {c['round']} | {c['name']} | {c.get('family', '')} | {score} | {c['decision']} |")
    lines += ["", "## Left in the residual", "", "```", *out.get("unexplained", {}).get("text", []), "```",
              "", f"Correlation of the residual with measured inputs: {out['aux_correlation']}.", "",
              *[f"- {note}" for note in out.get("correlated_inputs", [])], "",
              f"Wall time: {out['wall_time_s']:.1f} s.", ""]
    return "\n".join(lines)


def _error_rows(out: dict) -> list[dict]:
    """The rows of the error table of ``report.md`` (NRMSE of the force, %)."""
    rows = [{"model": f"before: {out['base']['name']}", "train": out["error_before"],
             "held-out": out["heldout_error_before"]},
            {"model": f"after: {out['model']}", "train": out["error_after"], "leave-one-record-out": out.get("cv_error_after"),
             "held-out": out["heldout_error_after"]},
            {"model": "after, validation started unloaded", "train": None,
             "held-out": out["heldout_error_after_unloaded_start"]},
            {"model": "after, samples after the state window only", "train": None,
             "held-out": out["heldout_error_after_excluding_state_window"]}]
    for b in out.get("baselines", []):
        rows.append({"model": f"baseline {b['model']}", "train": b["error"], "leave-one-record-out": b.get("cv_error"),
                     "held-out": b["heldout_error"],
                     "held-out, unloaded start": b["heldout_error_unloaded_start"]})
    if "measured_input_model" in out:
        m = out["measured_input_model"]
        rows.append({"model": f"uses measured inputs {', '.join(m['uses_measured_inputs'])}: {m['model']}",
                     "train": m["error"], "held-out": m["heldout_error"]})
    return rows


def _effect_rows(out: dict) -> list[dict]:
    return [{"effect": e["name"], "parameter": n, "value": p["value"], "unit": p["unit"], "meaning": p["meaning"]}
            for e in out["effects"] for n, p in e["parameters"].items()]


def write_device_report(d: Diagnosis, train: list[DeviceCase], validate: list[DeviceCase], out: dict,
                        folder, command: str | None = None) -> list[Path]:
    """Write the figures, ``report.md`` and ``index.html`` of a device diagnosis into ``folder``;
    return the paths. ``out`` is the JSON object of the CLI; ``command``, the command line that
    made the report, is shown on ``index.html``."""
    from hbis.reports.html import Section, summary_tables, write_index

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = [save(diagnostic_figure(d, train), folder / "diagnostic.png", dpi=90),
             save(residuals_figure(d, train, validate), folder / "residuals.png", dpi=80)]
    if validate:
        paths.append(save(validation_figure(d, validate), folder / "validation.png", dpi=80))
    md = folder / "report.md"
    md.write_text(_markdown(out), encoding="utf-8")
    sections = [
        Section("effects found", text=f"Training tests: {', '.join(out['train'])}; validation tests: "
                f"{', '.join(out['validate']) or '—'}.", tables=[
                    ("identified parameters", _effect_rows(out)),
                    ("effects", [{"effect": e["name"], "family": e.get("family"), "description": e["description"]}
                                 for e in out["effects"]]),
                    ("errors (NRMSE of the force, %)", _error_rows(out))]),
        Section("figures", figures=paths),
        Section("candidates", tables=[("every candidate's decision", out["candidates"])]),
        Section("all results", tables=summary_tables(
            out, skip=("effects", "candidates", "report"))),
    ]
    index = write_index(folder, f"hbis diagnose: {out['model']}", command, sections, files=[md])
    return paths + [md, index]


def write_release_report(out: dict, folder, command: str | None = None) -> list[Path]:
    """Write ``diagnosis.json`` (``out``, the JSON object of the building-level loop, NaN as null) and an
    ``index.html`` of its effects, errors (NRMSE %, mean over channels), candidates and
    identified isolation parameters into ``folder``; return the paths. ``command``, the command
    line that made the report, is shown on ``index.html``."""
    from hbis.io import strict_json
    from hbis.reports.html import Section, summary_tables, write_index

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    js = folder / "diagnosis.json"
    js.write_text(strict_json.dumps(out, indent=2, default=float))
    errors = {k: out.get(k) for k in ("error_before", "error_after", "heldout_error_before", "heldout_error_after",
                                      "heldout_identified_error") if k in out}
    effects = [{"effect": e["name"], "parameter": n, "value": p["value"], "unit": p["unit"], "meaning": p["meaning"]}
               for e in out.get("effects", []) for n, p in e["parameters"].items()]
    sections = [
        Section("effects and errors", text=out.get("error_unit", ""), tables=[
            ("effects added", effects or {"effects added": "none"}), ("errors (NRMSE, %)", errors)]),
        Section("candidates", tables=[("every candidate's decision", out.get("candidates", []))]),
        Section("all results", tables=summary_tables(out, skip=("effects", "candidates", "report", *errors))),
    ]
    index = write_index(folder, f"hbis diagnose (release tests): {out.get('model', '')}", command, sections,
                        files=[js])
    return [js, index]
