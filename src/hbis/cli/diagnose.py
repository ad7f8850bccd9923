"""``hbis diagnose DATASET [--train ID ...] [--validate ID ...] [--json] [--report DIR]``.

Runs the loop of :mod:`hbis.loop.diagnose` on a device-test dataset (``"kind": "device"``):
a Coulomb slider is fitted to the training tests, the residual ranks the candidate effects, the
leading ones are refitted and kept only if the held-out error drops by a clear margin and the
BIC agrees, and the validation tests give the held-out error before and after. Every ``error_*``
is an NRMSE of the force in percent, RMS(model − measured)/RMS(measured), averaged over records.

The stroke-only models are the result; with ``--measured-inputs`` the final model plus the
measured auxiliary channels (for a band brake: the band-tension actuator forces, which read
nearly the friction force itself) is fitted too and reported apart.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hbis.cli import _json
from hbis.errors import ConfigError, RecordError
from hbis.io.records import load_device_test

if TYPE_CHECKING:  # the loop compiles numba kernels and imports the optimiser: imported in run()
    from hbis.loop.diagnose import DeviceCase, Diagnosis
    from hbis.loop.effects import Effect

#: Models a user tries first, reported beside the loop's result (effects added to Coulomb).
BASELINES = ((), ("viscous",), ("bouc_wen",), ("lugre",))


def register(subparsers) -> None:
    """Add the ``diagnose`` sub-command."""
    p = subparsers.add_parser(
        "diagnose",
        help="find the effects a model lacks from its residual; error before and after",
        description="Fit the base model to the training tests, rank candidate effects by the "
        "residual they explain, add those that lower the held-out error, and report the error "
        "before and after on the validation tests (device-test datasets).",
    )
    p.add_argument("dataset", help="dataset folder")
    p.add_argument("--train", nargs="+", action="extend", metavar="ID",
                   help="training test ids; repeated flags add up (default: all but --validate)")
    p.add_argument("--validate", nargs="+", action="extend", metavar="ID",
                   help="validation test ids, repeatable (default: the test whose stroke is least periodic)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--report", metavar="DIR", help="write figures and report.md into DIR")
    p.add_argument("--measured-inputs", action="store_true",
                   help="also fit a model that uses the measured auxiliary channels (reported apart)")
    p.add_argument("--seed", type=int, default=1, help="CMA-ES seed (default 1)")
    p.add_argument("--max-evaluations", type=int, default=3000, metavar="N",
                   help="CMA-ES evaluations per run and fit (default 3000)")
    p.add_argument("--scheduler", default="local", metavar="ADDR",
                   help="as for `hbis identify`: 'local' (default), 'processes', 'sync' or a Dask scheduler address")
    p.set_defaults(func=run)


def _sidecars(folder: Path) -> dict[str, tuple[Path, str | None]]:
    if not folder.is_dir():
        raise RecordError(f"{folder}: not a directory")
    out = {}
    for side in sorted(folder.glob("*.json")):
        if side.name == "truth.json":
            continue
        try:
            meta = json.loads(side.read_text(encoding="utf-8-sig"))
        except json.JSONDecodeError as exc:
            raise RecordError(f"{side}: not valid JSON ({exc})") from None
        out[str(meta.get("test_id", side.stem))] = (side, meta.get("kind"))
    if not out:
        raise RecordError(f"{folder}: no test sidecar (*.json) found")
    return out


def periodicity(u: np.ndarray) -> float:
    """Fraction of the stroke's power within ±2 bins of its largest spectral peak (1: a pure sine)."""
    a = np.abs(np.fft.rfft(u - u.mean())) ** 2
    k = int(np.argmax(a))
    return float(a[max(k - 2, 0):k + 3].sum() / a.sum()) if a.sum() > 0 else 1.0


def _split(records: dict, train, validate) -> tuple[list[str], list[str]]:
    ids = list(records)
    for name, chosen in (("--train", train), ("--validate", validate)):
        unknown = [i for i in chosen or () if i not in records]
        if unknown:
            raise ConfigError(f"{name}: unknown test id(s) {unknown}; the dataset has {ids}")
    if validate is None:
        validate = [min(ids, key=lambda i: periodicity(records[i].stroke_m))] if len(ids) > 1 else []
    if train is None:
        train = [i for i in ids if i not in validate]
    overlap = sorted(set(train) & set(validate))
    if overlap:
        raise ConfigError(f"tests {overlap} are both in --train and --validate")
    if not train:
        raise ConfigError("no training test left (give --train)")
    return list(train), list(validate)


def _aux_channels(records: list) -> tuple[str, ...]:
    """Force channels other than the device force, present in every record (measured inputs)."""
    sets = [{n for n, c in r.channels.items() if c.quantity == "force" and n != r.force_channel}
            for r in records]
    return tuple(sorted(set.intersection(*sets))) if sets else ()


def _effect_json(effect: Effect, params: dict) -> dict:
    return {
        "name": effect.name,
        "description": effect.description,
        "uses_measured_input": effect.uses_measured_input,
        "parameters": {p.name: {"value": params[p.name], "unit": p.unit, "meaning": p.meaning}
                       for p in effect.parameters if p.name in params},
    }


#: |ρ| from which the residual is said to correlate with a measured input.
CORRELATION_NOTE = 0.3


def correlated_inputs(corr: dict) -> list[str]:
    """Sentences naming the measured inputs the base residual correlates with (|ρ| >= 0.3)."""
    out = []
    for name, rho in corr.get("base", {}).items():
        if abs(rho) >= CORRELATION_NOTE:
            after = corr.get("final", {}).get(name)
            out.append(f"the base residual correlates with measured input {name!r} (rho = {rho:+.2f}"
                       + (f"; final residual {after:+.2f})" if after is not None else ")")
                       + ": a model that uses it reads the force it should predict; reported apart")
    return out


def summary(d: Diagnosis, train: list[str], validate: list[str], extra: dict) -> dict:
    """The JSON object of a diagnosis (keys of issue 5 plus the baselines and diagnostics)."""
    from hbis.loop.diagnose import STATE_WINDOW_FRACTION

    f = d.final
    return {
        "train": train,
        "validate": validate,
        "model": f.model.label(),
        "base": _effect_json(f.model.base, f.params),
        "effects": [_effect_json(e, f.params) for e in f.model.effects],
        "error_before": d.error_before,
        "error_after": d.error_after,
        "heldout_error_before": d.heldout_error_before,
        "heldout_error_after": d.heldout_error_after,
        "heldout_error_after_unloaded_start": _mean(d.validate_errors_unloaded.get(f.model.label(), {})),
        "heldout_error_after_excluding_state_window": _mean(d.validate_errors_after_window.get(f.model.label(), {})),
        "initial_state": {
            "method": f"initial state (element core: slider position p0_m; Bouc-Wen/LuGre/Dahl: z0) fitted on "
                      f"the first {STATE_WINDOW_FRACTION:.0%} of each validation record, device parameters fixed; "
                      "'unloaded_start' starts at p0 = 0, z0 = 0",
            "estimated": d.validate_states.get(f.model.label(), {}),
        },
        "candidates": [{"name": c.name, "round": c.round, "score": c.score, "decision": c.decision,
                        "heldout_window_error": c.held_error, "delta_bic": c.delta_bic} for c in d.candidates],
        "train_errors": d.train_errors,
        "validate_errors": d.validate_errors,
        "unexplained_structure": {"terms": d.sparse.terms, "explained": d.sparse.explained},
        "aux_correlation": d.aux_correlation,
        "correlated_inputs": correlated_inputs(d.aux_correlation),
        "wall_time_s": d.wall_time_s,
        **extra,
    }


def run(args) -> int:
    from hbis.loop.diagnose import baselines, device_case, diagnose_device, fit_device_model, validate_fit
    from hbis.loop.effects import DEVICE_EFFECTS, measured_input_effect

    t0 = time.perf_counter()
    folder = Path(args.dataset)
    found = _sidecars(folder)
    if any(kind == "release" for _, kind in found.values()):
        return _run_release(args, folder, t0)
    sidecars = {i: p for i, (p, _) in found.items()}
    records = {i: load_device_test(p) for i, p in sidecars.items()}
    train, validate = _split(records, args.train, args.validate)
    aux = _aux_channels([records[i] for i in train + validate])
    tr = [device_case(records[i], aux) for i in train]
    va = [device_case(records[i], aux, hold_out=False) for i in validate]
    kw = {"seed": args.seed, "max_evaluations": args.max_evaluations}
    d = diagnose_device(tr, va, **kw)
    by_name = {e.name: e for e in DEVICE_EFFECTS}
    base_rows = []
    for fit, val in baselines(tr, va, d.scales, [[by_name[n] for n in b] for b in BASELINES], **kw):
        base_rows.append({"model": fit.model.label(), "error": float(np.mean(list(
            _train_errors(fit, tr).values()))), "heldout_error": _mean(val.errors),
            "heldout_error_unloaded_start": _mean(val.errors_unloaded), "initial_state": val.states,
            "parameters": fit.params})
    extra = {"baselines": base_rows}
    measured = None
    if args.measured_inputs and aux:
        model = d.final.model.with_effect(measured_input_effect(aux))
        mfit = fit_device_model(model, tr, d.scales, start=d.final.params, **kw)
        val = validate_fit(mfit, va, d.scales)
        measured = {"model": model.label(), "uses_measured_inputs": list(aux),
                    "error": float(np.mean(list(_train_errors(mfit, tr).values()))),
                    "heldout_error": _mean(val.errors), "initial_state": val.states, "parameters": mfit.params}
        extra["measured_input_model"] = measured
    out = summary(d, train, validate, extra)
    out["wall_time_s"] = time.perf_counter() - t0
    if args.report:
        import shlex
        import sys

        from hbis.reports.loop_plots import write_device_report

        out["report"] = [str(p) for p in write_device_report(d, tr, va, out, args.report,
                                                              command=shlex.join(["hbis", *sys.argv[1:]]))]
    if args.json:
        print(_json.dumps(out, indent=2, default=float))
    else:
        _print(out)
    return 0


def _run_release(args, folder: Path, t0: float) -> int:
    """Release-test datasets: the building-level loop (:func:`hbis.loop.release.diagnose_release`)."""
    from hbis.loop.release import diagnose_release

    out = diagnose_release(folder, train=args.train, validate=args.validate, seed=args.seed).as_dict()
    out["wall_time_s"] = time.perf_counter() - t0
    if args.report:
        import shlex
        import sys

        from hbis.reports.loop_plots import write_release_report

        out["report"] = [str(p) for p in write_release_report(out, args.report,
                                                               command=shlex.join(["hbis", *sys.argv[1:]]))]
    if args.json:
        print(_json.dumps(out, indent=2, default=float))
    else:
        print(f"effects added: {', '.join(e['name'] for e in out['effects']) or 'none'}")
        print(f"error (NRMSE, mean over channels): {_fmt(out['error_before'])} -> {_fmt(out['error_after'])}; "
              f"held out: {_fmt(out['heldout_error_before'])} -> {_fmt(out['heldout_error_after'])} "
              f"(identified model before the loop: {_fmt(out['heldout_identified_error'])})")
        for c in out["candidates"]:
            print(f"  {c['name']:28s} {c['decision']}")
    return 0


def _train_errors(fit, cases: list[DeviceCase]) -> dict[str, float]:
    from hbis.loop.diagnose import case_errors

    return case_errors(fit.model, fit.params, cases)


def _mean(d: dict) -> float | None:
    return float(np.mean(list(d.values()))) if d else None


def _fmt(v) -> str:
    return "—" if v is None else f"{v:.1f} %"


def _print(out: dict) -> None:
    print(f"train:    {', '.join(out['train'])}")
    print(f"validate: {', '.join(out['validate']) or '—'}")
    print(f"model:    {out['model']}")
    for e in out["effects"]:
        print(f"  + {e['name']}: {e['description']}")
        for n, p in e["parameters"].items():
            print(f"      {n} = {p['value']:.4g} {p['unit']}  ({p['meaning']})")
    print(f"error (train):    {_fmt(out['error_before'])} -> {_fmt(out['error_after'])}")
    print(f"error (held-out): {_fmt(out['heldout_error_before'])} -> {_fmt(out['heldout_error_after'])}")
    for b in out["baselines"]:
        print(f"baseline {b['model']}: train {_fmt(b['error'])}, held-out {_fmt(b['heldout_error'])}")
    for note in out["correlated_inputs"]:
        print(note)
    if "measured_input_model" in out:
        m = out["measured_input_model"]
        print(f"uses measured inputs {m['uses_measured_inputs']}: {m['model']}: held-out {_fmt(m['heldout_error'])}")
    print(f"wall time {out['wall_time_s']:.1f} s")
