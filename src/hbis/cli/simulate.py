"""``hbis simulate CONFIG [--solver NAME] [--dt S] [--out FILE.npz] [--plot FILE.png]``."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from hbis.config import load_config, simulate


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
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the simulation and print a summary."""
    cfg = load_config(args.config)
    res = simulate(cfg, solver=args.solver, dt=args.dt, duration=args.duration)
    print(summary(res))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        res.to_npz(args.out)
        print(f"wrote {args.out}")
    if args.plot:
        from hbis.reports.simulation_plots import plot_simulation

        plot_simulation(res, args.plot, title=str(args.config.name))
        print(f"wrote {args.plot}")
    return 0


def summary(res) -> str:
    """A few lines an engineer checks first: peaks, residual, stick phases,
    apparent period, energy balance."""
    u_b = res.u[:, 0]
    phases = res.stick_phases() if res.stick.shape[1] else []
    lines = [
        f"solver {res.solver}: {res.time.size - 1} steps of {res.dt * 1e3:g} ms in {res.wall_s:.4f} s",
        f"base displacement: start {u_b[0] * 1e3:.2f} mm, peak |u_b| {np.abs(u_b).max() * 1e3:.2f} mm, "
        f"final {u_b[-1] * 1e3:.2f} mm",
        f"peak absolute acceleration per DOF (g): "
        + ", ".join(f"{x:.4f}" for x in np.abs(res.a_abs).max(axis=0) / 9.80665),
    ]
    if phases:
        rest = phases[-1][0] if phases[-1][1] >= res.time[-1] else None
        lines.append(f"base stick phases: {len(phases)}" + (f", at rest from t = {rest:.3f} s" if rest else ""))
        rev = reversal_times(res)
        if len(rev) >= 2:
            lines.append(f"first cycle (release to second reversal): {rev[1]:.3f} s")
    lines.append(f"energy balance error: {res.energy_balance_error:.2e} of the input energy")
    return "\n".join(lines)


def reversal_times(res) -> list[float]:
    """Times, s, at which the base velocity changes sign or the base stops
    (the release at t = 0 excluded)."""
    s = np.sign(res.v[:, 0])
    direct = np.flatnonzero(s[1:] * s[:-1] < 0) + 1
    stops = np.flatnonzero((s[1:] == 0) & (s[:-1] != 0)) + 1
    return [float(res.time[i]) for i in np.union1d(direct, stops) if res.time[i] > 0.1]
