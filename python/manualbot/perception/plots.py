"""Figures of the perception stage (thesis Fig. 4.10-4.14): clusters over the frame, VFH bars.

Matplotlib (Agg backend, no display needed); every function returns the figure and writes a PNG
when ``path`` is given (exactly that name; constrained layout, so nothing is clipped).
"""

from __future__ import annotations

from collections.abc import Sequence
from os import PathLike

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from manualbot.plots.figure import new_figure, save_figure  # noqa: E402

from .cloud import PointCloud  # noqa: E402
from .features import Cluster  # noqa: E402

__all__ = ["plot_clusters", "plot_vfh", "plot_frame"]

_BLOCKS = (("f1", 0, 45), ("f2", 45, 90), ("f3", 90, 135), ("size", 135, 180), ("viewpoint", 180, 308))


def _colors(n: int) -> np.ndarray:
    return plt.get_cmap("tab10" if n <= 10 else "tab20")(np.arange(n) % (10 if n <= 10 else 20))[:, :3]


def plot_clusters(cloud: PointCloud, clusters: Sequence[Cluster], ax: plt.Axes | None = None, path: str | PathLike[str] | None = None) -> Figure:
    """The frame with each cluster painted in its own colour.

    An organized cloud is drawn as an image (grey = scene, black = invalid pixels); an
    unorganized one as an x-y scatter (camera frame, y down).
    """
    fig = ax.figure if ax is not None else new_figure((8, 6))
    ax = ax if ax is not None else fig.add_subplot(1, 1, 1)
    cols = _colors(len(clusters))
    if cloud.is_organized:
        img = np.zeros((len(cloud), 3))
        if cloud.colors is not None:
            img[:] = cloud.colors.mean(axis=1, keepdims=True) / 255.0 * 0.6
        else:
            img[cloud.finite_mask] = 0.4
        for c, col in zip(clusters, cols, strict=False):
            img[c.indices] = col
        ax.imshow(img.reshape(cloud.height, cloud.width, 3))
        ax.set_axis_off()
    else:
        m = cloud.finite_mask
        ax.scatter(cloud.points[m, 0], cloud.points[m, 1], s=0.2, c="0.7")
        for c, col in zip(clusters, cols, strict=False):
            ax.scatter(c.points[:, 0], c.points[:, 1], s=1.0, color=col)
        ax.invert_yaxis()
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    for k, (c, col) in enumerate(zip(clusters, cols, strict=False)):
        ax.plot([], [], "s", color=col, label=f"{k}: {len(c.points)} pts, z={c.centroid[2]:.2f} m")
    if clusters:
        ax.legend(loc="lower right", fontsize=7)
    ax.set_title(f"{len(clusters)} clusters")
    if path is not None:
        save_figure(fig, path, dpi=120, close=False)
    return fig


def plot_vfh(histograms: Sequence[np.ndarray] | np.ndarray, labels: Sequence[str] | None = None, ax: plt.Axes | None = None, path: str | PathLike[str] | None = None) -> Figure:
    """VFH histogram(s) as bars over the 308 bins, the f1/f2/f3/size/viewpoint blocks marked."""
    hs = [np.asarray(histograms)] if np.asarray(histograms).ndim == 1 else [np.asarray(h) for h in histograms]
    fig = ax.figure if ax is not None else new_figure((10, 3.5))
    ax = ax if ax is not None else fig.add_subplot(1, 1, 1)
    cols = _colors(len(hs))
    for k, (h, col) in enumerate(zip(hs, cols, strict=True)):
        ax.step(np.arange(len(h)), h, where="mid", color=col, lw=0.8, label=None if labels is None else labels[k])
    for name, a, b in _BLOCKS:
        ax.axvline(a - 0.5, color="0.8", lw=0.5)
        ax.text((a + b) / 2, ax.get_ylim()[1] * 0.95, name, ha="center", va="top", fontsize=8)
    ax.set_xlim(-0.5, 307.5)
    ax.set_xlabel("VFH bin [index]")
    ax.set_ylabel("points in bin [%]")
    if labels is not None:
        ax.legend(fontsize=7)
    if path is not None:
        save_figure(fig, path, dpi=120, close=False)
    return fig


def plot_frame(cloud: PointCloud, clusters: Sequence[Cluster], path: str | PathLike[str] | None = None) -> Figure:
    """Clusters over the frame (top) and their VFHs (bottom) in one figure."""
    fig = new_figure((10, 10))
    plot_clusters(cloud, clusters, ax=fig.add_subplot(2, 1, 1))
    ax = fig.add_subplot(2, 1, 2)
    if clusters:
        plot_vfh([c.vfh for c in clusters], labels=[f"cluster {k}" for k in range(len(clusters))], ax=ax)
    if path is not None:
        save_figure(fig, path, dpi=120, close=False)
    return fig
