"""``hbis simulate CONFIG [--solver NAME] [--dt S] [--out FILE.npz] [--plot FILE.png] [--json]``.

The engine (numba), the QP solvers and matplotlib are imported inside :func:`run`,
so that building the command-line parser stays fast.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(sub) -> None:
    """Add the ``simulate`` sub-command."""
    p = sub.add_parser("simulate", help="simulate a configured building and load",
                       description="Simulate the building and load of a TOML config with the MLF engine.")
    p.add_argument("config", type=Path, help="TOML config (see examples/augusta_test9.toml)")
    p.add_argument("--solver", help="per-step QP backend (see `hbis solvers`); overrides the config")
    p.add_argument("--dt", type=float, help="time step, s; overrides the config")
    p.add_argument("--duration", type=float, help="simulated time, s; overrides the config")
    p.add_argument("--out", type=Path, help="write the response to this .npz file")
    p.add_argument("--plot", type=Path, help="write a summary figure (PNG)")
    p.add_argument("--json", action="store_true",
                   help="print the summary as one JSON object (SI units, keys named with them)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the simulation and print a summary (text, or one JSON object with
    ``--json``, which then lists the files written under ``"wrote"``)."""
    from hbis.config import load_config
    from hbis.engine import simulate

    cfg = load_config(args.config)
    res = simulate(cfg, solver=args.solver, dt=args.dt, duration=args.duration)
    as_json = getattr(args, "json", False)
    if not as_json:
        print(summary(res))
    wrote = []
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        res.to_npz(args.out)
        wrote.append(args.out)
    if args.plot:
        from hbis.reports.simulation_plots import plot_simulation

        plot_simulation(res, args.plot, title=str(args.config.name))
        wrote.append(args.plot)
    if as_json:
        from hbis.io import strict_json

        print(strict_json.dumps({**summary_data(res), "wrote": [str(p) for p in wrote]}, indent=2))
    else:
        for path in wrote:
            print(f"wrote {path}")
    return 0


#: Standard gravity, m/s² (accelerations are reported in g).
G = 9.80665


def summary_data(res) -> dict[str, Any]:
    """The summary as plain numbers: what :func:`summary` prints, in SI units
    (m, s; accelerations in g), with None where the text omits a line.

    Keys: ``solver``, ``solver_steps`` (steps per backend), ``steps``, ``dt_s``,
    ``wall_s``, ``base_displacement_m`` (``start``, ``peak_abs``, ``final``),
    ``peak_abs_acceleration_g`` (per DOF, base first), ``base_stick_phases`` (None
    without sliders), ``at_rest_from_s`` (start of the final stick phase, if it
    lasts to the end), ``first_cycle_s`` (release to second reversal),
    ``energy_balance_error`` (fraction of the input energy), ``max_kkt_residual``
    (fraction of capacity).
    """
    import numpy as np

    u_b = res.u[:, 0]
    has_sliders = res.stick.shape[1] > 0
    phases = res.stick_phases() if has_sliders else []
    rest = first_cycle = None
    if phases:
        rest = phases[-1][0] if phases[-1][1] >= res.time[-1] else None
        rev = reversal_times(res)
        if len(rev) >= 2:
            first_cycle = rev[1]
    return {
        "solver": res.solver,
        "solver_steps": {name: int(k) for name, k in res.solver_steps.items()},
        "steps": int(res.time.size - 1),
        "dt_s": res.dt,
        "wall_s": float(res.wall_s),
        "base_displacement_m": {"start": float(u_b[0]), "peak_abs": float(np.abs(u_b).max()),
                                "final": float(u_b[-1])},
        "peak_abs_acceleration_g": (np.abs(res.a_abs).max(axis=0) / G).tolist(),
        "base_stick_phases": len(phases) if has_sliders else None,
        "at_rest_from_s": rest,
        "first_cycle_s": first_cycle,
        "energy_balance_error": float(res.energy_balance_error),
        "max_kkt_residual": float(res.max_kkt_residual),
    }


def summary(res) -> str:
    """A few lines an engineer checks first: peaks, residual, stick phases,
    apparent period, energy balance."""
    d = summary_data(res)
    disp = {k: v * 1e3 for k, v in d["base_displacement_m"].items()}
    lines = [
        f"solver {d['solver']}: {d['steps']} steps of {d['dt_s'] * 1e3:g} ms in {d['wall_s']:.4f} s",
        f"base displacement: start {disp['start']:.2f} mm, peak |u_b| {disp['peak_abs']:.2f} mm, "
        f"final {disp['final']:.2f} mm",
        "peak absolute acceleration per DOF (g): " + ", ".join(f"{x:.4f}" for x in d["peak_abs_acceleration_g"]),
    ]
    if d["base_stick_phases"]:
        rest = d["at_rest_from_s"]
        lines.append(f"base stick phases: {d['base_stick_phases']}"
                     + (f", at rest from t = {rest:.3f} s" if rest else ""))
        if d["first_cycle_s"] is not None:
            lines.append(f"first cycle (release to second reversal): {d['first_cycle_s']:.3f} s")
    lines.append(f"energy balance error: {d['energy_balance_error']:.2e} of the input energy")
    return "\n".join(lines)


def reversal_times(res) -> list[float]:
    """Times, s, at which the base velocity changes sign or the base stops
    (the release at t = 0 excluded)."""
    import numpy as np

    s = np.sign(res.v[:, 0])
    direct = np.flatnonzero(s[1:] * s[:-1] < 0) + 1
    stops = np.flatnonzero((s[1:] == 0) & (s[:-1] != 0)) + 1
    return [float(res.time[i]) for i in np.union1d(direct, stops) if res.time[i] > 0.1]
