"""The one place that picks matplotlib's backend (off-screen ``Agg``) and saves figures.

Every module that draws imports ``plt`` from here, so the backend is set once, before
``pyplot`` is first imported, and PNGs are written atomically.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402  (after the backend, on purpose)

from plantlab.plants.trajectory import atomic_write  # noqa: E402

__all__ = ["plt", "save_figure"]


def save_figure(fig: matplotlib.figure.Figure, path: str | Path, dpi: int = 100) -> Path:
    """Write ``fig`` as a PNG atomically and close it; return the path."""
    path = Path(path)
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=dpi))
    plt.close(fig)
    return path
