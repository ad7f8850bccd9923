"""Figures and report of the loop on a device-test dataset (``hbis diagnose --report DIR``).

* ``diagnostic.png`` — the plots that point to the effect: force vs stroke and force vs velocity of
  the training tests, and the base (Coulomb) residual binned against the distance and the time since
  the last reversal, the velocity and the stroke, with η² (how much each variable explains);
* ``residuals.png`` — residual of the base and of the final model over time and its spectrum,
  training and validation;
* ``validation.png`` — measured and modelled force of every validation test, against time and stroke;
* ``report.md`` — the effects with their identified parameters and physical meaning, the error table,
  the baselines and every candidate's decision.

matplotlib is imported inside the functions with the Agg backend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hbis.loop.diagnose import DeviceCase, Diagnosis, Fit, force_residual
from hbis.loop.residuals import binned_residual, residual_spectrum, reversal_state

__all__ = ["write_device_report"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _force(fit: Fit, case: DeviceCase, state: dict | None = None) -> np.ndarray:
    x = {n: np.array([v]) for n, v in {**fit.params, **(state or {})}.items()}
    return fit.model.simulate(x, case.inp)[0]


def _diagnostic(d: Diagnosis, train: list[DeviceCase], path: Path) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(2, 3, figsize=(16, 9))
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
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _residuals(d: Diagnosis, train: list[DeviceCase], validate: list[DeviceCase], path: Path) -> Path:
    plt = _pyplot()
    cases = train + validate
    fig, ax = plt.subplots(len(cases), 2, figsize=(16, 2.2 * len(cases)), squeeze=False,
                           gridspec_kw={"width_ratios": (3, 1)})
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
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def _validation(d: Diagnosis, validate: list[DeviceCase], path: Path) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(len(validate), 2, figsize=(15, 4 * len(validate)), squeeze=False)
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
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def _pct(v) -> str:
    return "—" if v is None else f"{v:.1f}"


def _markdown(out: dict) -> str:
    lines = [f"# hbis diagnose: {out['model']}", "",
             f"Training tests: {', '.join(out['train'])}  ", f"Validation tests: {', '.join(out['validate']) or '—'}", "",
             "## Effects found", ""]
    for e in out["effects"]:
        lines.append(f"- **{e['name']}** — {e['description']}")
        for n, p in e["parameters"].items():
            lines.append(f"  - `{n}` = {p['value']:.4g} {p['unit']} — {p['meaning']}")
    lines += ["", "## Errors (NRMSE of the force, %)", "",
              "| model | train | held-out |", "|---|---|---|"]
    lines.append(f"| before: {out['base']['name']} | {_pct(out['error_before'])} | {_pct(out['heldout_error_before'])} |")
    lines.append(f"| after: {out['model']} | {_pct(out['error_after'])} | {_pct(out['heldout_error_after'])} |")
    lines.append(f"| after, validation started unloaded | | {_pct(out['heldout_error_after_unloaded_start'])} |")
    lines.append(f"| after, samples after the state window only | | "
                 f"{_pct(out['heldout_error_after_excluding_state_window'])} |")
    for b in out.get("baselines", []):
        lines.append(f"| baseline {b['model']} | {_pct(b['error'])} | {_pct(b['heldout_error'])} "
                     f"(unloaded start {_pct(b['heldout_error_unloaded_start'])}) |")
    if "measured_input_model" in out:
        m = out["measured_input_model"]
        lines.append(f"| uses measured inputs {', '.join(m['uses_measured_inputs'])}: {m['model']} "
                     f"| {_pct(m['error'])} | {_pct(m['heldout_error'])} |")
    lines += ["", f"Initial state: {out['initial_state']['method']}; estimated {out['initial_state']['estimated']}.",
              "", "## Candidates", "", "| round | candidate | score | decision |", "|---|---|---|---|"]
    for c in out["candidates"]:
        lines.append(f"| {c['round']} | {c['name']} | {c['score']:.3f} | {c['decision']} |")
    u = out["unexplained_structure"]
    lines += ["", "## Left in the residual", "",
              f"Sparse regression on generic state features explains {100 * u['explained']:.1f} % of the final "
              f"residual variance: " + (", ".join(f"{k} ({v:+.2f} kN)" for k, v in u["terms"].items()) or "nothing") + ".",
              "", f"Correlation of the residual with measured inputs: {out['aux_correlation']}.", "",
              *[f"- {note}" for note in out.get("correlated_inputs", [])], "",
              f"Wall time: {out['wall_time_s']:.1f} s.", ""]
    return "\n".join(lines)


def write_device_report(d: Diagnosis, train: list[DeviceCase], validate: list[DeviceCase], out: dict,
                        folder) -> list[Path]:
    """Write the figures and ``report.md`` of a device diagnosis into ``folder``; return the paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = [_diagnostic(d, train, folder / "diagnostic.png"),
             _residuals(d, train, validate, folder / "residuals.png")]
    if validate:
        paths.append(_validation(d, validate, folder / "validation.png"))
    md = folder / "report.md"
    md.write_text(_markdown(out), encoding="utf-8")
    return paths + [md]
