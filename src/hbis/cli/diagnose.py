"""``hbis diagnose DATASET [--train ID ...] [--validate ID ...] [--json] [--report DIR]``.

Device-test datasets (``"kind": "device"``) go to :func:`hbis.loop.device.diagnose_device_dataset`
(the rounds of :mod:`hbis.loop.core` with the model chosen by leave-one-record-out
cross-validation over the training tests, the one-state baselines, the pointer at what is left);
release-test datasets to the building-level loop. This module only parses and formats. Every
``error_*`` is an NRMSE of the force in percent, RMS(model − measured)/RMS(measured), averaged
over records.

The stroke-only models are the result; with ``--measured-inputs`` the final model plus the
measured auxiliary channels (for a band brake: the band-tension actuator forces, which read
nearly the friction force itself) is fitted too and reported apart.
"""

from __future__ import annotations

import time
from pathlib import Path

from hbis.cli import checked_mass
from hbis.io import strict_json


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
    p.add_argument("--mass", type=float, metavar="T",
                   help="release tests: building mass [t] of the tests without a push force (default: the mass "
                        "of a test that has one)")
    p.add_argument("--seed", type=int, default=1, help="CMA-ES seed (default 1)")
    p.add_argument("--max-evaluations", type=int, default=1500, metavar="N",
                   help="CMA-ES evaluations per fit of a device model (default 1500)")
    p.add_argument("--scheduler", default="local", metavar="ADDR",
                   help="release datasets: the identification and the loop's refits, as for `hbis identify`: "
                        "'local' (default), 'processes', 'sync' or a Dask scheduler address (device-test fits "
                        "run in this process)")
    p.set_defaults(func=run)


def run(args) -> int:
    from hbis.loop.device import device_sidecars

    t0 = time.perf_counter()
    folder = Path(args.dataset)
    found = device_sidecars(folder)
    if any(kind == "release" for _, kind in found.values()):
        return _run_release(args, folder, t0)
    from hbis.loop.device import diagnose_device_dataset

    if args.scheduler not in ("local", "sync"):
        import sys

        print(f"hbis diagnose: note: the device-test fits run in this process (each is a compiled loop over "
              f"the records); --scheduler {args.scheduler} applies to release-test datasets", file=sys.stderr)
    res = diagnose_device_dataset(folder, train=args.train, validate=args.validate, seed=args.seed,
                                  progress=None, measured_inputs=args.measured_inputs,
                                  max_evaluations=args.max_evaluations)
    out = res.as_dict()
    out["wall_time_s"] = time.perf_counter() - t0
    if args.report:

        from hbis.reports.loop_plots import write_device_report

        out["report"] = [str(p) for p in write_device_report(res.diagnosis, list(res.train_cases),
                                                              list(res.validate_cases), out, args.report,
                                                              command=args.command_line)]
    if args.json:
        print(strict_json.dumps(out, indent=2, default=float))
    else:
        _print(out)
    return 0


def _run_release(args, folder: Path, t0: float) -> int:
    """Release-test datasets: the building-level loop (:func:`hbis.loop.release.diagnose_release`)."""
    from hbis.loop.release import diagnose_release

    scheduler = None if args.scheduler == "sync" else args.scheduler
    d = diagnose_release(folder, train=args.train, validate=args.validate, seed=args.seed, scheduler=scheduler,
                         mass_t=checked_mass(args.mass))
    out = d.as_dict()
    out["wall_time_s"] = time.perf_counter() - t0
    if args.report:

        from hbis.reports.loop_plots import write_release_report

        out["model_files"] = _write_release_models(d, folder, Path(args.report))

        out["report"] = [str(p) for p in write_release_report(out, args.report,
                                                               command=args.command_line)]
    if args.json:
        print(strict_json.dumps(out, indent=2, default=float))
    else:
        print(f"effects added: {', '.join(e['name'] + ' (' + e['family'] + ')' for e in out['effects']) or 'none'}")
        for a in out["ambiguous"]:
            print(f"  ambiguous: {a['statement']}; to separate them: {a['separating_test']}")
        print(f"error (NRMSE, mean over channels): {_fmt(out['error_before'])} -> {_fmt(out['error_after'])}; "
              f"held out: {_fmt(out['heldout_error_before'])} -> {_fmt(out['heldout_error_after'])} "
              f"(identified model before the loop: {_fmt(out['heldout_identified_error'])})")
        for c in out["candidates"]:
            print(f"  {c['name']:28s} {c['family']:26s} {c['decision']}")
        for f in out["findings"]:
            print(f"finding ({f['stage']}): {f['detail']}")
        print(out["unexplained"]["text"])
    return 0


def _write_release_models(d, folder: Path, report: Path) -> dict:
    """Write each test's augmented and base model as config files into ``report``; return the
    files and the channel errors [%] each gives against its record (rerun from the file)."""
    from hbis.config import load_config
    from hbis.identify.datasets import isolation_data, load_processed
    from hbis.loop.release.export import config_errors, model_configs

    tests = [*d.final.isolation, *d.heldout_isolation]
    data = {pr.test_id: isolation_data(pr) for pr in load_processed(folder, tests)}
    report.mkdir(parents=True, exist_ok=True)
    out = {}
    for t, texts in model_configs(d, data).items():
        row = {}
        for label, text in texts.items():
            path = report / (f"{t}_model.toml" if label == "final" else f"{t}_base_model.toml")
            path.write_text(text)
            row[label] = {"file": str(path), "errors": config_errors(load_config(path), data[t])}
        out[t] = row
    return out


def _fmt(v) -> str:
    return "—" if v is None else f"{v:.1f} %"


def _print(out: dict) -> None:
    print(f"train:    {', '.join(out['train'])}")
    print(f"validate: {', '.join(out['validate']) or '—'}")
    print(f"model:    {out['model']}")
    for e in out["effects"]:
        print(f"  + {e['name']} [{e['family']}]: {e['description']}")
        for n, p in e["parameters"].items():
            print(f"      {n} = {p['value']:.4g} {p['unit']}  ({p['meaning']})")
    print(f"error (train):                {_fmt(out['error_before'])} -> {_fmt(out['error_after'])}")
    print(f"error (leave-one-record-out): {_fmt(out['cv_error_before'])} -> {_fmt(out['cv_error_after'])}")
    print(f"error (held-out):             {_fmt(out['heldout_error_before'])} -> {_fmt(out['heldout_error_after'])}")
    for b in out["baselines"]:
        print(f"baseline {b['model']}: train {_fmt(b['error'])}, leave-one-record-out {_fmt(b['cv_error'])}, "
              f"held-out {_fmt(b['heldout_error'])}")
    for f in out["findings"]:
        print(f"finding ({f['stage']}): {f['detail']}")
    for note in out["correlated_inputs"]:
        print(note)
    if "measured_input_model" in out:
        m = out["measured_input_model"]
        print(f"uses measured inputs {m['uses_measured_inputs']}: {m['model']}: held-out {_fmt(m['heldout_error'])}")
    print("what is left:")
    for line in out["unexplained"]["text"]:
        print("  " + line)
    print(f"wall time {out['wall_time_s']:.1f} s")
