"""Summary figure of a simulation: displacements, absolute accelerations,
isolation hysteresis and energy histories.

The figure is a :class:`matplotlib.figure.Figure` made without ``pyplot`` (no backend is
selected); matplotlib is imported only when a figure is made.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from hbis.reports._figure import new_figure, save

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["simulation_figure", "plot_simulation"]


def simulation_figure(res, title: str = "", fig: "Figure | None" = None) -> "Figure":
    """2×2 summary of a :class:`~hbis.engine.SimulationResult`: displacements (mm) and absolute
    accelerations (g) of every level, isolation hysteresis (kN vs mm) and energies (kN·m).

    Drawn into ``fig`` if given, else into a new 12 × 8 in figure; the figure is returned."""
    fig = new_figure(fig, figsize=(12, 8), layout="constrained")
    names = ["base"] + [f"floor {k}" for k in range(1, res.u.shape[1])]
    ax = fig.subplots(2, 2)
    for k, name in enumerate(names):
        ax[0, 0].plot(res.time, res.u[:, k] * 1e3, label=name, lw=1)
        ax[0, 1].plot(res.time, res.a_abs[:, k] / 9.80665, label=name, lw=0.8)
    ax[0, 0].set(xlabel="time (s)", ylabel="displacement (mm)", title="displacement relative to the ground")
    ax[0, 1].set(xlabel="time (s)", ylabel="acceleration (g)", title="absolute acceleration")
    ax[0, 0].legend()
    ub = res.u[:, 0] * 1e3
    ax[1, 0].plot(ub, res.F_e.sum(axis=1), label="rubber F_e", lw=1)
    ax[1, 0].plot(ub, res.F_f.sum(axis=1), label="sliders F_f", lw=1)
    ax[1, 0].set(xlabel="base displacement (mm)", ylabel="force (kN)", title="isolation hysteresis")
    ax[1, 0].legend()
    e = res.energy
    for series, label in ((e.input, "input E_I"), (e.kinetic, "kinetic"),
                          (e.strain_superstructure + e.strain_rubber, "strain"), (e.viscous, "viscous"),
                          (e.plastic_rubber, "rubber plastic"), (e.friction, "friction")):
        ax[1, 1].plot(res.time, series, label=label, lw=1)
    ax[1, 1].set(xlabel="time (s)", ylabel="energy (kN·m)",
                 title=f"energy (balance error {res.energy_balance_error:.1e})")
    ax[1, 1].legend(fontsize=8)
    for a in ax.flat:
        a.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig


def plot_simulation(res, path, title: str = "") -> Path:
    """Write the :func:`simulation_figure` of ``res`` to ``path`` (PNG, 110 dpi); return the path."""
    return save(simulation_figure(res, title), path, dpi=110)
