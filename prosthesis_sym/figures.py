"""Figures: matplotlib on the Agg backend, written atomically (temporary file, then rename)."""

from __future__ import annotations

import io
from pathlib import Path

from .files import write_atomic

__all__ = ["new_figure", "save_figure"]


def new_figure(rows: int = 1, cols: int = 1, **kwargs):
    """A (figure, axes) pair on the Agg backend, without touching pyplot's global state."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=kwargs.pop("figsize", (7.0, 4.5)), layout="constrained")
    axes = fig.subplots(rows, cols, **kwargs)
    return fig, axes


def save_figure(fig, path: str | Path, dpi: int = 120) -> Path:
    """Save ``fig`` as a PNG at ``path`` atomically; returns the path.

    Works for figures from :func:`new_figure` and from ``pyplot`` alike
    (closing a pyplot figure stays the caller's job).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if fig.canvas is None or not hasattr(fig.canvas, "print_png"):
        FigureCanvasAgg(fig)
    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=dpi, format="png")
    return write_atomic(path, buffer.getvalue())
