"""Matplotlib plumbing shared by the plotting modules: an Agg figure and an atomic PNG save.

Figures are drawn on the Agg canvas without pyplot's global state, so the commands
work on machines without a display and never leak figures between calls.
"""

from __future__ import annotations

import os

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from simulate.support import atomic_path


def figure(width: float, height: float) -> Figure:
    """A new ``Figure`` of ``width`` x ``height`` inches with constrained layout."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path: str | os.PathLike, dpi: int = 120) -> None:
    """Write ``fig`` to ``path`` as PNG, atomically (temporary file, then rename)."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
