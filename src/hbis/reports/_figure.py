"""Backend-free figure helpers shared by the report modules.

Figures are :class:`matplotlib.figure.Figure` objects made directly, never through
``matplotlib.pyplot``: no backend is selected or switched (a notebook keeps its own), no
global figure registry holds them, and ``Figure.savefig`` renders PNG files with the Agg
canvas by itself. matplotlib is imported here only when a figure is made.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure


def new_figure(fig: "Figure | None" = None, *, figsize: tuple[float, float], layout: str | None = None) -> "Figure":
    """Return ``fig`` if given (emptied, its size and layout left to the caller), else a new
    :class:`~matplotlib.figure.Figure` of ``figsize`` inches with the ``layout`` engine."""
    if fig is not None:
        fig.clear()
        return fig
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout=layout)


def save(fig: "Figure", path: str | Path, dpi: int = 110, **kwargs) -> Path:
    """Write ``fig`` as an image file at ``path`` (folders made as needed); return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, **kwargs)
    return path
