"""Matplotlib figures without pyplot's global state (safe in worker processes); write them with
:func:`pipelines.artefacts.save_png`."""

from __future__ import annotations

__all__ = ["new_figure"]


def new_figure(width: float, height: float, dpi: int = 100):
    """A detached Agg figure of ``width`` x ``height`` inches."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig
