"""One way to make and save a figure: constrained layout (titles, labels and legends are kept
inside the canvas), the exact file name the caller asked for, written atomically."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from manualbot.atomicio import atomic_path  # noqa: E402

# Formats matplotlib's Agg/vector back ends write; any other suffix (or none) is written as PNG
# under the exact name given (matplotlib alone would append ".png" to a name without one).
FORMATS = frozenset({"png", "pdf", "svg", "jpg", "jpeg", "tif", "tiff", "webp", "eps", "ps"})


def new_figure(figsize: tuple[float, float]) -> Figure:
    """A figure with constrained layout."""
    return plt.figure(figsize=figsize, layout="constrained")


def save_figure(fig: Figure, path: str | Path, dpi: int = 110, close: bool = True) -> Path:
    """Write ``fig`` to exactly ``path`` (format from its suffix, PNG otherwise), atomically."""
    dest = Path(path)
    fmt = dest.suffix.lower().lstrip(".")
    fmt = fmt if fmt in FORMATS else "png"
    if str(dest.parent):
        dest.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(dest, suffix=f".{fmt}") as tmp:
        fig.savefig(tmp, dpi=dpi, format=fmt)
    if close:
        plt.close(fig)
    return dest


__all__ = ["new_figure", "save_figure", "FORMATS"]
