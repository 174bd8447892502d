"""DMP figures like the thesis's Fig. 3.11 (demonstration vs reproduction), Fig. 3.12 (adapted
to new goals) and Fig. 3.13 (online goal change)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from manualbot.dmp import Trajectory  # noqa: E402


def plot_reproduction(
    t: NDArray[np.float64],
    Y: NDArray[np.float64],
    reproduction: Trajectory,
    columns: Sequence[str],
    path: str | Path,
    title: str = "Demonstration and DMP reproduction",
) -> Path:
    """One panel per dimension: demonstration (dots) and reproduction (line) over time."""
    d = Y.shape[1]
    cols = min(4, d)
    rows = int(np.ceil(d / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.4 * rows), squeeze=False)
    for j in range(rows * cols):
        ax = axes[j // cols][j % cols]
        if j >= d:
            ax.axis("off")
            continue
        ax.plot(t, Y[:, j], ".", ms=2.5, color="0.55", label="demonstration")
        ax.plot(reproduction.t, reproduction.y[:, j], "-", lw=1.3, color="C0", label="DMP")
        ax.set_title(columns[j], fontsize=9)
        ax.set_xlabel("t [s]", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_adapted_3d(
    Y: NDArray[np.float64],
    rollouts: Sequence[Trajectory],
    labels: Sequence[str],
    path: str | Path,
    title: str = "DMP adapted to new goals",
) -> Path:
    """3-D paths of the first three dimensions: the demonstration and each adapted rollout."""
    fig = plt.figure(figsize=(6.4, 5.2))
    ax = fig.add_subplot(projection="3d")
    ax.plot(Y[:, 0], Y[:, 1], Y[:, 2], ".", ms=2, color="0.55", label="demonstration")
    for k, (traj, label) in enumerate(zip(rollouts, labels)):
        ax.plot(traj.y[:, 0], traj.y[:, 1], traj.y[:, 2], "-", color=f"C{k}", label=label)
        ax.scatter(*traj.y[-1, :3], color=f"C{k}", s=25, marker="x")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=7)
    ax.set_title(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_goal_change(
    fixed: Trajectory,
    changed: Trajectory,
    t_change: float,
    path: str | Path,
    columns: Sequence[str] = ("x", "y", "z"),
    title: str = "Online goal change",
) -> Path:
    """Position and acceleration of the first three dimensions with and without a goal change."""
    fig, axes = plt.subplots(2, 3, figsize=(10, 5), sharex=True)
    for j in range(3):
        axes[0][j].plot(fixed.t, fixed.y[:, j], "--", color="0.5", label="original goal")
        axes[0][j].plot(changed.t, changed.y[:, j], "-", color="C3", label="goal changed")
        axes[1][j].plot(fixed.t, fixed.ydd[:, j], "--", color="0.5")
        axes[1][j].plot(changed.t, changed.ydd[:, j], "-", color="C3")
        for row in (0, 1):
            axes[row][j].axvline(t_change, color="k", lw=0.6, ls=":")
        axes[0][j].set_title(columns[j], fontsize=9)
        axes[1][j].set_xlabel("t [s]")
    axes[0][0].set_ylabel("position")
    axes[1][0].set_ylabel("acceleration")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def _save(fig: plt.Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
