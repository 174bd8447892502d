"""DMP figures like the thesis's Fig. 3.11 (demonstration vs reproduction), Fig. 3.12 (adapted
to new goals) and Fig. 3.13 (online goal change). Every axis names its unit."""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from manualbot.dmp import Trajectory
from manualbot.errors import InvalidInput
from manualbot.plots.figure import new_figure, save_figure

# A column whose unit nobody stated is labelled with this.
UNSTATED = "demo units"
_NOTE_PART = re.compile(r"^(?P<names>[^\[\]]+)\[(?P<unit>[^\]]+)\]$")


def column_units(columns: Sequence[str], units: str | Sequence[str] = "") -> list[str]:
    """Each column's unit, from a list or from a note like ``"x, y, z, dist [m]; angle [rad]"``
    (``"unit axis"`` and other dimensionless units become ``"1"``)."""
    if not isinstance(units, str):
        if len(units) != len(columns):
            raise InvalidInput(f"{len(units)} units for {len(columns)} columns")
        return [str(u) for u in units]
    found: dict[str, str] = {}
    for part in units.split(";"):
        m = _NOTE_PART.match(part.strip())
        if m:
            unit = m["unit"].strip()
            for name in m["names"].split(","):
                found[name.strip()] = "1" if unit in ("unit", "unit axis", "-", "") else unit
    return [found.get(c, UNSTATED) for c in columns]


def _derivative_unit(unit: str, order: int) -> str:
    if unit == UNSTATED:
        return f"{UNSTATED}/s{'²' if order == 2 else ''}"
    base = "" if unit == "1" else unit
    return f"{base}/s{'²' if order == 2 else ''}" if base else f"1/s{'²' if order == 2 else ''}"


def plot_reproduction(
    t: NDArray[np.float64],
    Y: NDArray[np.float64],
    reproduction: Trajectory,
    columns: Sequence[str],
    path: str | Path,
    title: str = "Demonstration and DMP reproduction",
    units: str | Sequence[str] = "",
) -> Path:
    """One panel per dimension: demonstration (dots) and reproduction (line) over time [s],
    each y axis in its column's unit (``units``: a list, or a note as :func:`column_units` reads)."""
    d = Y.shape[1]
    cols = min(4, d)
    rows = int(np.ceil(d / cols))
    unit_of = column_units(columns, units)
    fig = new_figure((3.2 * cols, 2.5 * rows + 0.4))
    axes = fig.subplots(rows, cols, squeeze=False)
    for j in range(rows * cols):
        ax = axes[j // cols][j % cols]
        if j >= d:
            ax.axis("off")
            continue
        ax.plot(t, Y[:, j], ".", ms=2.5, color="0.55", label="demonstration")
        ax.plot(reproduction.t, reproduction.y[:, j], "-", lw=1.3, color="C0", label="DMP")
        ax.set_title(columns[j], fontsize=9)
        ax.set_xlabel("t [s]", fontsize=8)
        ax.set_ylabel(f"{columns[j]} [{unit_of[j]}]", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(title)
    return save_figure(fig, path)


def plot_adapted_3d(
    Y: NDArray[np.float64],
    rollouts: Sequence[Trajectory],
    labels: Sequence[str],
    path: str | Path,
    title: str = "DMP adapted to new goals",
    unit: str = "m",
) -> Path:
    """3-D paths of the first three dimensions (a position in ``unit``): the demonstration and
    each adapted rollout, goals marked with x."""
    fig = new_figure((6.8, 5.6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(Y[:, 0], Y[:, 1], Y[:, 2], ".", ms=2, color="0.55", label="demonstration")
    for k, (traj, label) in enumerate(zip(rollouts, labels, strict=True)):
        ax.plot(traj.y[:, 0], traj.y[:, 1], traj.y[:, 2], "-", color=f"C{k}", label=label)
        ax.scatter(*traj.y[-1, :3], color=f"C{k}", s=25, marker="x")
    ax.set_xlabel(f"x [{unit}]")
    ax.set_ylabel(f"y [{unit}]")
    ax.set_zlabel(f"z [{unit}]")
    ax.set_box_aspect(None, zoom=0.85)  # room for the z label inside the canvas
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(title)
    return save_figure(fig, path)


def plot_goal_change(
    fixed: Trajectory,
    changed: Trajectory,
    t_change: float,
    path: str | Path,
    columns: Sequence[str] = ("x", "y", "z"),
    title: str = "Online goal change",
    units: str | Sequence[str] = "",
) -> Path:
    """Position and acceleration of the first three dimensions with and without a goal change
    (time in s; position in the columns' unit, acceleration in that unit per s²)."""
    unit_of = column_units(columns, units)
    fig = new_figure((10.5, 5.4))
    axes = fig.subplots(2, 3, sharex=True)
    for j in range(3):
        axes[0][j].plot(fixed.t, fixed.y[:, j], "--", color="0.5", label="original goal")
        axes[0][j].plot(changed.t, changed.y[:, j], "-", color="C3", label="goal changed")
        axes[1][j].plot(fixed.t, fixed.ydd[:, j], "--", color="0.5")
        axes[1][j].plot(changed.t, changed.ydd[:, j], "-", color="C3")
        for row in (0, 1):
            axes[row][j].axvline(t_change, color="k", lw=0.6, ls=":")
        axes[0][j].set_title(columns[j], fontsize=9)
        axes[0][j].set_ylabel(f"{columns[j]} [{unit_of[j]}]", fontsize=8)
        axes[1][j].set_ylabel(f"acceleration [{_derivative_unit(unit_of[j], 2)}]", fontsize=8)
        axes[1][j].set_xlabel("t [s]")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(title)
    return save_figure(fig, path)
