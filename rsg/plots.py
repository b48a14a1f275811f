"""Figures without a screen: the pyplot module on the Agg backend, and an atomic PNG write."""

from __future__ import annotations

from pathlib import Path

from sim.files import atomic_path


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (imported when a figure is made)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: Path, dpi: int = 110) -> None:
    """Write ``fig`` as a PNG atomically and close it."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    pyplot().close(fig)
