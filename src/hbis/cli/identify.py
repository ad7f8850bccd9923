"""``hbis identify DATASET --stage isolation|superstructure|synthesis|full``: Chapter 3 identification.

Stage 1 (isolation) fits the rigid-superstructure model (Eq 3.3) to the absolute response of all
levels; stage 2 (superstructure) the fixed-base modal model driven by the base acceleration
(Eq 3.13); synthesis runs both and calibrates the superstructure mass scale λ of the full model
(Sec 4.7.1); full runs the synthesis (stage 1 with 10 runs, stage 2 with 6) and then identifies
every parameter at once with the full MLF model (:mod:`hbis.identify.full`), one run by default
starting from the two-stage result with steps of 2 % of each value, and reports both errors
(docs/one_stage.md). Start points and bounds: ``--start NAME=VALUE`` and ``--bounds NAME=LO:HI``
by the stage's parameter names — stage 1 ``m`` [t], ``k0``, ``k1`` [kN/m per bearing], ``Q`` [kN per
bearing], ``mu``, ``zeta`` [%]; stage 2 ``m1..mN`` [t], ``T1..TN`` [s], ``zeta1..zetaN`` [%],
``phi1..phi{N-1}`` (roof = 1).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hbis.cli import checked_mass
from hbis.io import strict_json
from hbis.errors import ConfigError
from hbis.model import Superstructure

if TYPE_CHECKING:  # the identification imports numba, cma and dask: imported in the functions below
    from hbis.identify.datasets import ProcessedRecord
    from hbis.identify.stage1 import IsolationIdentification
    from hbis.identify.stage2 import SuperstructureIdentification
    from hbis.identify.synthesis import Synthesis

STAGES = ("isolation", "superstructure", "synthesis", "full")
#: Parameters given in percent on the command line (and reported in percent).
_PERCENT = {"mu", "zeta"}


def register(subparsers) -> None:
    """Add the ``identify`` sub-command."""
    p = subparsers.add_parser(
        "identify",
        help="identify the isolation system, the superstructure or the full model from release tests",
        description="CMA-ES identification (thesis Ch 3) on the processed release tests of a dataset folder.",
    )
    p.add_argument("dataset", help="dataset folder (release tests <id>.csv.gz + <id>.json)")
    p.add_argument("--test", action="append", dest="tests", metavar="ID", help="test id (repeatable; default all)")
    p.add_argument("--stage", required=True, choices=STAGES, help="what to identify")
    p.add_argument("--runs", type=int, default=None,
                   help="IPOP-CMA-ES runs, population doubled at each (default 10; --stage full: runs of the "
                        "joint fit, default 1; its two-stage start fits stage 1 with 10 runs, stage 2 with 6)")
    p.add_argument("--seed", type=int, default=1, help="base seed of the runs (default 1)")
    p.add_argument("--scheduler", default="local", metavar="ADDR",
                   help="'local' (default: Dask threads in this process), 'processes' (a local Dask cluster of "
                        "worker processes), 'sync' (serial, in this process) or a Dask scheduler address")
    p.add_argument("--json", action="store_true", help="print JSON (an object for one test, an array for several)")
    p.add_argument("--report", metavar="DIR", help="write tables and figures into DIR")
    p.add_argument("--start", action="append", default=[], metavar="NAME=VALUE", help="start value of a parameter")
    p.add_argument("--bounds", action="append", default=[], metavar="NAME=LO:HI", help="search bounds of a parameter")
    p.add_argument("--mass", type=float, metavar="T",
                   help="known building mass [t] for stage 1 (default: from the sidecar's push_force_kN)")
    p.add_argument("--ramp", type=float, default=0.02, metavar="S", help="release ramp of the push load (default 0.02 s)")
    p.add_argument("--checkpoint", metavar="DIR", help="checkpoint every generation into DIR and resume from it")
    p.add_argument("--model", choices=("rigid", "flexible"), default="rigid",
                   help="stage-1 model: rigid superstructure (Eq 3.3, default) or the flexible building with "
                        "the superstructure of --superstructure")
    p.add_argument("--superstructure", metavar="FILE",
                   help="JSON of declared modal data for --model flexible: building_mass_t, masses_t (floors), "
                        "frequencies_hz, damping (ratios), modes (columns)")
    p.set_defaults(func=run)


def _number(text: str, option: str, item: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"{option} {item!r}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ConfigError(f"{option} {item!r}: {text!r} is not finite")
    return value


def _settings(args, known: tuple[str, ...] | None) -> tuple[dict, dict, dict]:
    """``--start``/``--bounds`` as name → value mappings, percent converted to ratios; with ``known``
    given, a name outside it is refused."""
    x0, lower, upper = {}, {}, {}

    def scale(name: str) -> float:
        return 0.01 if name in _PERCENT or name.startswith("zeta") else 1.0

    for option, items in (("--start", args.start), ("--bounds", args.bounds)):
        for item in items:
            name, sep, value = item.partition("=")
            name = name.strip()
            if not sep or not name:
                raise ConfigError(f"{option} {item!r}: expected NAME={'VALUE' if option == '--start' else 'LO:HI'}")
            if known is not None and name not in known:
                raise ConfigError(f"{option} {item!r}: unknown parameter {name!r} for this stage; known: {list(known)}")
            if option == "--start":
                x0[name] = _number(value, option, item) * scale(name)
            else:
                lo, sep2, hi = value.partition(":")
                if not sep2:
                    raise ConfigError(f"{option} {item!r}: expected NAME=LO:HI")
                lower[name] = _number(lo, option, item) * scale(name)
                upper[name] = _number(hi, option, item) * scale(name)
    return x0, lower, upper


def _known_names(args, n_floors: int) -> tuple[str, ...]:
    """The ``--start``/``--bounds`` names of ``args.stage`` on a building of ``n_floors`` floors."""
    from hbis.identify.stage1 import PHYSICAL_NAMES
    from hbis.identify.stage2 import parameter_names

    names = set(PHYSICAL_NAMES) if args.stage in ("isolation", "synthesis") else set()
    if args.stage in ("superstructure", "synthesis") and n_floors >= 1:  # no floors: stage 2 says so
        names |= set(parameter_names(n_floors))
    return tuple(sorted(names))


def _floors(pr: ProcessedRecord) -> int:
    """Floors above the base of a processed test (its accelerometer levels 1..N)."""
    return pr.processed.acc.shape[0] - 1


def _checkpoint(args, test_id: str, stage: str) -> Path | None:
    return None if args.checkpoint is None else Path(args.checkpoint) / f"{test_id}-{stage}.ckpt"


def _scheduler(args):
    return None if args.scheduler == "sync" else args.scheduler


def _declared_superstructure(args) -> Superstructure | None:
    """The floors per unit building mass for ``--model flexible``, from ``--superstructure``."""
    from hbis.identify.stage1 import per_unit_mass

    if args.model == "rigid":
        if args.superstructure:
            raise ConfigError("--superstructure is used by --model flexible only")
        return None
    if not args.superstructure:
        raise ConfigError("--model flexible needs --superstructure FILE (declared modal data)")
    path = Path(args.superstructure)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: not valid JSON ({exc})") from None
    keys = ("building_mass_t", "masses_t", "frequencies_hz", "damping", "modes")
    missing = [k for k in keys if k not in data]
    if missing:
        raise ConfigError(f"{path}: missing {missing}; expected keys {list(keys)}")
    try:
        ss = Superstructure.from_modal(data["masses_t"], data["frequencies_hz"], data["damping"], data["modes"])
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: malformed modal data ({exc})") from None
    return per_unit_mass(ss, float(data["building_mass_t"]))


def _stage1(args, pr: ProcessedRecord) -> IsolationIdentification:
    from hbis.identify.datasets import isolation_data
    from hbis.identify.stage1 import identify_isolation

    d = isolation_data(pr)
    return identify_isolation(
        d.disp, d.vel, d.dt, d.u0, push_force_kN=d.push_force_kN, mass_t=args.mass, **_isolation_settings(args),
        ramp_s=args.ramp, runs=args.runs, seed=args.seed,
        scheduler=_scheduler(args), checkpoint=_checkpoint(args, pr.test_id, "isolation"),
        superstructure=_declared_superstructure(args),
    )


def _search_settings(args, names: tuple[str, ...]) -> dict:
    """``--start``/``--bounds`` of ``names``, as ``{"x0": …, "lower": …, "upper": …}`` (the names
    themselves were checked by :func:`run`)."""
    x0, lower, upper = _settings(args, None)
    return {k: {n: v for n, v in d.items() if n in names} for k, d in (("x0", x0), ("lower", lower), ("upper", upper))}


def _superstructure_settings(args, n_floors: int) -> dict:
    from hbis.identify.stage2 import parameter_names

    return _search_settings(args, parameter_names(n_floors))


def _isolation_settings(args) -> dict:
    from hbis.identify.stage1 import PHYSICAL_NAMES

    return _search_settings(args, tuple(PHYSICAL_NAMES))


def _stage2(args, pr: ProcessedRecord) -> SuperstructureIdentification:
    from hbis.identify.datasets import superstructure_data
    from hbis.identify.pipeline import superstructure_search
    from hbis.identify.stage2 import identify_superstructure

    d = superstructure_data(pr)
    space, total = superstructure_search(d.rel_vel.shape[0], **_superstructure_settings(args, d.rel_vel.shape[0]),
                                         data=d)
    return identify_superstructure(
        d.base_acc, d.rel_vel, d.rel_acc, d.dt, space, rel_disp=d.rel_disp, total_mass=total, runs=args.runs,
        seed=args.seed, scheduler=_scheduler(args), checkpoint=_checkpoint(args, pr.test_id, "superstructure"),
    )


def _superstructure_dict(res: SuperstructureIdentification) -> dict:
    out = res.as_dict()
    ss = res.model.superstructure
    out["derived"] = {"K_ss": ss.K.tolist(), "C_ss": ss.C.tolist(), "periods": res.model.periods.tolist(),
                      "participation": res.model.participation.tolist(),
                      "units": {"K_ss": "kN/m", "C_ss": "kN s/m", "periods": "s", "participation": "-"}}
    return out


def _synthesis_dict(s: Synthesis, s1: dict, s2: dict, refined: dict) -> dict:
    """JSON of the synthesis: ``s1`` the (rigid) stage 1, ``refined`` its flexible refit the
    model is built from, ``s2`` stage 2."""
    b = s.building
    return {
        "parameters": {"isolation": refined["parameters"], "superstructure": s2["parameters"], "lambda": s.lam,
                       "base_mass": s.base_mass, "superstructure_mass": s.superstructure_mass,
                       "floor_masses": b.superstructure.masses.tolist()},
        "error": s.fitness,
        "lambda_on_bound": s.lambda_on_bound,
        "nrmse": {k: list(v) for k, v in s.nrmse.items()},
        "nrmse_window": {k: list(v) for k, v in s.nrmse_window.items()},
        "stage_nrmse": {"isolation": {"disp": s1["nrmse_disp"], "vel": s1["nrmse_vel"]},
                        "superstructure": {"rel_vel": s2["nrmse_vel"], "rel_acc": s2["nrmse_acc"]}},
        "repeat": {"isolation": s1["repeat"], "superstructure": s2["repeat"]},
        "runs": {"isolation": s1["runs"], "superstructure": s2["runs"]},
        "derived": {"isolation": refined["derived"], "K_ss": b.superstructure.K.tolist(), "C_ss": b.superstructure.C.tolist()},
        "isolation": s1,
        "isolation_refined": refined,
        "superstructure": s2,
    }


def _identify(args, pr: ProcessedRecord) -> tuple[dict, tuple]:
    from hbis.identify.datasets import superstructure_data
    from hbis.identify.full import WARM_START_RUNS
    from hbis.identify.pipeline import identify_building

    if args.stage == "isolation":
        r1 = _stage1(args, pr)
        return r1.as_dict(), (r1,)
    if args.stage == "superstructure":
        r2 = _stage2(args, pr)
        return _superstructure_dict(r2), (r2,)
    full = args.stage == "full"
    n_floors = superstructure_data(pr).rel_vel.shape[0]
    b = identify_building(
        pr, isolation_runs=WARM_START_RUNS["isolation"] if full else args.runs,
        superstructure_runs=WARM_START_RUNS["superstructure"] if full else args.runs,
        one_stage_runs=args.runs if full else 0, seed=args.seed, scheduler=_scheduler(args), ramp_s=args.ramp,
        mass_t=args.mass, isolation_search=_isolation_settings(args),
        superstructure_overrides=_superstructure_settings(args, n_floors),
        superstructure_model=_declared_superstructure(args),
        checkpoint=lambda stage: _checkpoint(args, pr.test_id, stage), progress=None if not args.json else False)
    syn = b.synthesis
    two = _synthesis_dict(syn, b.isolation.as_dict(), _superstructure_dict(b.superstructure), b.isolation_final.as_dict())
    two["before_refinement"] = {"lambda": b.rigid_synthesis.lam, "error": b.rigid_synthesis.fitness,
                                "nrmse": {k: list(v) for k, v in b.rigid_synthesis.nrmse.items()}}
    two["findings"] = [f.as_dict() for f in b.findings]
    results = (b.isolation, b.superstructure, syn)
    if not full:
        return two, results
    out = b.one_stage.as_dict()
    out["two_stage"] = two
    return out, results


def _fmt(x, spec=".4g") -> str:
    return "-" if x is None else format(x, spec)


def _print_text(stage: str, test_id: str, out: dict) -> None:
    print(f"test {test_id} — {stage}")
    if stage == "full":
        p = out["parameters"]
        print(f"  one-stage: m {_fmt(p.get('m'))} t, k0 {_fmt(p.get('k0'))}, k1 {_fmt(p.get('k1'))} kN/m, "
              f"Q {_fmt(p.get('Q'))} kN, mu {_fmt(100 * p['mu']) if 'mu' in p else '-'} %, error {out['error']:.5g}, "
              f"{out['evaluations']} evaluations at {out['evaluations_per_s']:.0f}/s")
        two = out["two_stage"]["nrmse"]
        for key in ("disp", "vel", "rel_vel", "rel_acc"):
            print(f"  NRMSE {key:>8}: one-stage " + " ".join(f"{v:6.2f}" for v in out["nrmse"][key])
                  + " %  | two-stage " + " ".join(f"{v:6.2f}" for v in two[key]) + " %")
        return
    if stage in ("isolation", "synthesis"):
        s1 = out if stage == "isolation" else out["isolation"]
        p = s1["parameters"]
        print(f"  m {_fmt(p['m'])} t ({s1['mass_source'] or 'not identifiable: no push force, no mass'}), "
              f"k0 {_fmt(p['k0'])}, k1 {_fmt(p['k1'])} kN/m, Q {_fmt(p['Q'])} kN per bearing, "
              f"mu {_fmt(p['mu'])} %, zeta {_fmt(p['zeta'])} %")
        held = ", ".join(f"{k} +{100 * v:.2g} % per 1 % step" for k, v in s1["bound_sensitivity"].items())
        print(f"  error {s1['error']:.5g}, repeat {s1['repeat']}, on bound {s1['on_bound'] or 'none'}"
              f"{' (fitness ' + held + ')' if held else ''}, weak directions {s1['weak_directions'] or 'none'}, "
              f"{s1['evaluations_per_s']:.0f} evaluations/s")
    if stage in ("superstructure", "synthesis"):
        s2 = out if stage == "superstructure" else out["superstructure"]
        p = s2["parameters"]
        print(f"  masses {np.round(p['masses'], 1).tolist()} t, f {np.round(p['frequencies'], 3).tolist()} Hz, "
              f"zeta {np.round(p['damping'], 2).tolist()} %, phi1 {np.round(np.array(p['modes'])[0], 3).tolist()}")
        print(f"  error {s2['error']:.5g}, repeat {s2['repeat']}, on bound {s2['on_bound'] or 'none'}")
    if stage == "synthesis":
        r, p = out["isolation_refined"], out["isolation_refined"]["parameters"]
        print(f"  stage 1 refined on the flexible model: m {_fmt(p['m'])} t, k0 {_fmt(p['k0'])}, k1 {_fmt(p['k1'])} "
              f"kN/m, Q {_fmt(p['Q'])} kN, mu {_fmt(p['mu'])} %, zeta {_fmt(p['zeta'])} %, error {r['error']:.5g}")
        print(f"  lambda {out['parameters']['lambda']:.4f}, base {out['parameters']['base_mass']:.1f} t, "
              f"floors {out['parameters']['superstructure_mass']:.1f} t, error {out['error']:.5g} "
              f"(with the rigid stage 1: {out['before_refinement']['error']:.5g})")
        for key, values in out["nrmse"].items():
            print(f"  NRMSE {key:>8}: " + " ".join(f"{v:6.2f}" for v in values) + " %")


def _write_model(path: Path, syn: Synthesis, pr: ProcessedRecord, args) -> None:
    """The synthesized model as a config file: ``hbis simulate`` reruns the test with it,
    ``hbis earthquake`` runs it under ground motions."""
    from hbis.config import config_toml
    from hbis.engine import Release
    from hbis.identify.datasets import isolation_data

    d = isolation_data(pr)
    text = config_toml(syn.building, Release(d.u0, args.ramp), d.dt, round((d.disp.shape[1] + 1) * d.dt + args.ramp, 6),
                       comment=f"Synthesized model of test {pr.test_id} ({pr.record.path}), "
                               f"hbis identify --stage synthesis --seed {args.seed} --runs {args.runs};\n"
                               f"λ = {syn.lam:.5f}, Eq 3.18 error {syn.fitness:.5g}; release from u0 = {d.u0} m.")
    path.write_text(text)


def run(args) -> int:
    """Identify every selected test; print text or JSON; write the report on request."""
    from hbis.identify.datasets import load_processed

    if args.runs is None:
        args.runs = 1 if args.stage == "full" else 10
    if args.runs < 1:
        raise ConfigError(f"--runs must be >= 1, got {args.runs}")
    checked_mass(args.mass)
    if not (math.isfinite(args.ramp) and args.ramp >= 0):
        raise ConfigError(f"--ramp must be >= 0 s, got {args.ramp}")
    _settings(args, None)  # reject malformed input before any work
    _declared_superstructure(args)
    tests = load_processed(args.dataset, args.tests)
    for pr in tests:  # and names the building does not have, before any identification
        _settings(args, _known_names(args, _floors(pr)))
    outputs = []
    for pr in tests:
        out, results = _identify(args, pr)
        outputs.append({"test_id": pr.test_id, "stage": args.stage, **out})
        if args.report:

            from hbis.reports.identify_plots import write_report

            command = args.command_line
            if args.stage == "synthesis":  # before the page, which links it
                Path(args.report).mkdir(parents=True, exist_ok=True)
                _write_model(Path(args.report) / f"{pr.test_id}_model.toml", results[2], pr, args)
            # the full stage's figures are those of the two-stage model it starts from
            if args.stage == "full":
                write_report(args.report, "synthesis", pr, results,
                             {"test_id": pr.test_id, "stage": "synthesis", **out["two_stage"]}, ramp_s=args.ramp,
                             command=command)
            else:
                write_report(args.report, args.stage, pr, results, outputs[-1], ramp_s=args.ramp, command=command)
        if not args.json:
            _print_text(args.stage, pr.test_id, out)
    if args.json:
        print(strict_json.dumps(outputs[0] if len(outputs) == 1 else outputs, indent=2))
    return 0
