"""``hbis earthquake CONFIG RECORD... [--scale-to-code] [--json] [--report DIR]``.

Runs the building of a model config under each ground-motion record (its own load is
replaced; the building starts at rest, undeformed) and prints, per record, the peak demands
of thesis §4.8 and the set mean; with a code spectrum (``--ag-g`` …) also the code
displacement demand d(T_is, ζ) of Eq 4.41, and with ``--scale-to-code`` the records are
first scaled to the NTC08 rule (mean spectrum ≥ 90 % of the code spectrum on
0.15 s – 1.2·T_is).  Without ``--scale-to-code`` every record runs as recorded (scale 1).

A progress bar over the records goes to stderr when stderr is a terminal and the study runs
longer than 2 s, with ``--json`` too (the JSON is on stdout); redirected, stderr gets none.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hbis.io import strict_json
from hbis.errors import ConfigError

__all__ = ["register"]


def register(subparsers) -> None:
    """Add the ``earthquake`` sub-command."""
    p = subparsers.add_parser(
        "earthquake",
        help="response of the building to earthquake records (peak demands, code demand)",
        description=__doc__.split("\n\n")[1],
    )
    p.add_argument("config", type=Path, help="model config (TOML), e.g. examples/augusta_test9.toml")
    p.add_argument("records", type=Path, nargs="+", metavar="RECORD", help="PEER .AT2 or time,acc CSV (+ .json)")
    p.add_argument("--scale-to-code", action="store_true", help="scale the set to the code spectrum (NTC08 rule)")
    p.add_argument("--scaling-rule", choices=("common", "per-record"), default="common",
                   help="one factor for all records (default) or per-record factors; see docs/earthquake.md")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--report", type=Path, metavar="DIR", help="write figures and study.json into DIR")
    site = p.add_argument_group("code spectrum (needed for the code demand and --scale-to-code)")
    site.add_argument("--code", choices=("ntc08", "ec8"), default="ntc08")
    site.add_argument("--ag-g", type=float, help="a_g on rock, g (e.g. 0.289 for the SLV of the thesis)")
    site.add_argument("--F0", type=float, help="NTC08 plateau amplification F0")
    site.add_argument("--TC-star", type=float, help="NTC08 T_C*, s")
    site.add_argument("--soil", default="A", choices=("A", "B", "C", "D", "E"), help="ground class (default A)")
    site.add_argument("--topography", default="T1", help="NTC08 category T1-T4 or S_T value (default T1)")
    site.add_argument("--ec8-type", type=int, default=1, choices=(1, 2), help="EC8 spectrum type")
    site.add_argument("--T-is", type=float, help="effective period of the isolation system, s (thesis: 2.44)")
    site.add_argument("--zeta-is", type=float, help="its equivalent damping ratio, fraction (thesis: 0.187)")
    study = p.add_argument_group("study")
    study.add_argument("--rubber-thickness", type=float, default=0.15,
                       help="total rubber thickness t_r of a bearing, m, for gamma = u_b/t_r (default 0.15)")
    study.add_argument("--drift-limit", type=float, default=2.0 / 3.0 * 0.005,
                       help="inter-story drift limit, fraction (default NTC08 SLS 2/3*0.5%%)")
    study.add_argument("--story-heights", type=_floats, help="story heights, m, comma-separated (default: config)")
    study.add_argument("--solver", help="engine backend (default: config)")
    study.add_argument("--dt", type=float, help="simulation time step, s (default: config)")
    study.add_argument("--tail", type=float, default=10.0, help="free vibration simulated after each record, s")
    p.set_defaults(func=run)


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def _spectrum(args):
    """The code spectrum asked for, or None when no a_g is given."""
    from hbis.earthquake.code import eurocode8_spectrum, ntc08_spectrum

    if args.ag_g is None:
        return None
    if args.code == "ec8":
        return eurocode8_spectrum(args.ag_g, args.soil, args.ec8_type)
    missing = [flag for flag, value in (("--F0", args.F0), ("--TC-star", args.TC_star)) if value is None]
    if missing:
        raise ConfigError(f"the NTC08 spectrum needs {' and '.join(missing)}")
    try:
        topography = float(args.topography)
    except ValueError:
        topography = args.topography
    return ntc08_spectrum(args.ag_g, args.F0, args.TC_star, args.soil, topography)


def run(args) -> int:
    """Run the study; print a table or JSON; write the report if asked."""
    import hbis
    from hbis.earthquake.code import code_displacement_demand
    from hbis.earthquake.response import run_study
    from hbis.earthquake.scaling import scale_to_code
    from hbis.io.ground_motion import read_ground_motion

    config = hbis.load_config(args.config)
    records = [read_ground_motion(path) for path in args.records]
    spectrum = _spectrum(args)
    scaling = None
    if args.scale_to_code:
        if spectrum is None or args.T_is is None:
            raise ConfigError("--scale-to-code needs a code spectrum (--ag-g, and --F0 --TC-star for NTC08) and --T-is")
        scaling = scale_to_code(records, spectrum, args.T_is, rule=args.scaling_rule)
    demand = None
    if spectrum is not None and args.T_is is not None and args.zeta_is is not None:
        demand = code_displacement_demand(spectrum, args.T_is, args.zeta_is)
    study = run_study(
        config, records, scaling=scaling, story_heights_m=args.story_heights,
        rubber_thickness_m=args.rubber_thickness, drift_limit=args.drift_limit, code_demand_m=demand,
        T_is=args.T_is, zeta_is=args.zeta_is, solver=args.solver, dt=args.dt, tail_s=args.tail,
        keep_histories=args.report is not None, progress=None,
    )
    out = study.to_dict()
    if spectrum is not None:
        out["code_spectrum"] = spectrum.label
    if args.report is not None:
        _report(args.report, study, spectrum, records, out, args.command_line)
    if args.json:
        print(strict_json.dumps(out, indent=2))
    else:
        _print_table(study, spectrum)
    return 0


def _report(out_dir: Path, study, spectrum, records, out, command: str) -> None:
    from hbis.reports.earthquake_plots import write_report

    write_report(out_dir, study, spectrum, [r.name for r in records], out, command=command)


def _print_table(study, spectrum) -> None:
    print(f"{'record':<32}{'scale':>7}{'PGA[g]':>8}{'u_b[cm]':>9}{'gamma':>7}{'u_res[cm]':>10}"
          f"{'max a[g]':>9}{'max drift[%]':>13}{'E err':>9}")
    for r in study.records:
        print(f"{r.name:<32}{r.scale:>7.3f}{r.pga_g:>8.3f}{100 * r.peak_base_displacement_m:>9.2f}"
              f"{r.gamma_max:>7.2f}{100 * r.residual_m:>10.2f}{max(r.peak_floor_acceleration_g):>9.3f}"
              f"{100 * max(r.peak_drift):>13.4f}{r.energy_balance_error:>9.1e}")
    m = study.mean
    print(f"{'mean':<32}{'':>7}{'':>8}{100 * m['peak_base_displacement_m']:>9.2f}{m['gamma_max']:>7.2f}"
          f"{100 * m['residual_m']:>10.2f}{max(m['peak_floor_acceleration_g']):>9.3f}"
          f"{100 * max(m['peak_drift']):>13.4f}")
    print(f"drift limit {100 * study.drift_limit:.2f} %, t_r = {study.rubber_thickness_m} m")
    if study.code_demand_m is not None:
        print(f"code demand d(T_is={study.T_is} s, zeta={study.zeta_is}) = {100 * study.code_demand_m:.2f} cm"
              f" [{spectrum.label}]")
    if study.scaling is not None:
        s = study.scaling
        print(f"scaling ({s.rule}): min mean/code = {s.min_ratio:.4f} at T = {s.critical_period:.3f} s "
              f"over {s.periods[0]:.2f}-{s.periods[-1]:.2f} s")
