"""Figures like the thesis's: Fig. 3.7 (3-D trajectories of the markers B, I, T) and Figs. 3.8 /
3.9 (finger distance L and mean squared velocity with the segmentation points)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from manualbot.plots.figure import new_figure, save_figure
from manualbot.tracking.hand import HandTrajectory

if TYPE_CHECKING:
    from manualbot.segmentation import Segmentation

_COLOURS = {"B": "#d4b000", "I": "#1f3fd6", "T": "#d62020"}
_SEG_COLOURS = {"reach": "#9ecae1", "transport": "#a1d99b", "withdraw": "#fdd0a2", "move": "#dddddd",
                "grasp": "#e6550d", "release": "#31a354", "press": "#756bb1"}


def plot_trajectory_3d(traj: HandTrajectory, path: str | Path, truth: HandTrajectory | None = None,
                       title: str = "Glove markers") -> Path:
    """Fig. 3.7: the 3-D paths of B, I and T [mm] in the robot frame; ground truth, when given,
    dashed and drawn on top of the tracked paths so it stays visible where they agree."""
    fig = new_figure((7.2, 6.4))
    ax = fig.add_subplot(projection="3d")
    ax.computed_zorder = False  # draw in the order given: the truth stays above the tracked paths
    for m in "BIT":
        p = getattr(traj, m) * 1e3
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=_COLOURS[m], lw=1.6, alpha=0.55, label=f"{m} tracked", zorder=1)
    if truth is not None:
        for m in "BIT":
            q = getattr(truth, m) * 1e3
            ax.plot(q[:, 0], q[:, 1], q[:, 2], color="k", lw=0.9, ls=(0, (4, 3)), zorder=2,
                    label="ground truth" if m == "B" else None)
    allp = np.vstack([getattr(traj, m) for m in "BIT"]) * 1e3
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    if allp.size:
        ax.set_box_aspect(np.maximum(np.ptp(allp, axis=0), 1.0), zoom=0.85)  # equal scale; room for labels
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.set_title(title + (" (dashed black: ground truth)" if truth is not None else ""))
    ax.legend(loc="upper left", fontsize=8)
    return save_figure(fig, path)


def plot_segmentation(seg: Segmentation, path: str | Path, truth: list[dict] | None = None) -> Path:
    """Figs. 3.8 / 3.9: L [mm] and MSV [m^2/s^2] over time, segments shaded, boundaries marked
    (ground-truth boundaries as ticks on top when given)."""
    fig = new_figure((11, 6.2))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    t = seg.t
    a1.plot(t, seg.finger_distance * 1e3, color="k", lw=1.2)
    a1.set_ylabel("finger distance L [mm]")
    a2.plot(t, seg.msv, color="k", lw=1.2)
    a2.axhline(seg.thresholds["msv_high"], color="grey", ls=":", lw=1)
    a2.axhline(seg.thresholds["msv_low"], color="grey", ls="--", lw=1)
    a2.set_ylabel("MSV [m²/s²]")
    a2.set_xlabel("time [s]")
    for s in seg.segments:
        for ax in (a1, a2):
            ax.axvspan(t[s.start], t[s.end], color=_SEG_COLOURS.get(s.label, "#eeeeee"), alpha=0.5, lw=0)
            ax.axvline(t[s.start], color="k", lw=0.5, alpha=0.6)
            ax.axvline(t[s.end], color="k", lw=0.5, alpha=0.6)
        a1.text(0.5 * (t[s.start] + t[s.end]), 0.97, s.label, ha="center", va="top", fontsize=7, rotation=90,
                transform=a1.get_xaxis_transform())
    if truth:
        # on the top edge in axes coordinates: the markers must not stretch the L axis
        ticks = [t[min(k, len(t) - 1)] for p in truth for k in (p["start"], p["end"])]
        a1.plot(ticks, np.ones(len(ticks)), "v", color="r", ms=4, transform=a1.get_xaxis_transform(), clip_on=False)
    for sa in seg.sub_actions:
        a2.annotate(sa.label, xy=(0.5 * (t[sa.start] + t[sa.end]), 0.92), xycoords=("data", "axes fraction"),
                    ha="center", fontsize=9, weight="bold")
    fig.suptitle("Segmentation (shaded: segments; dotted/dashed: MSV entry/stop thresholds"
                 + ("; red ticks: ground truth" if truth else "") + ")", fontsize=10)
    return save_figure(fig, path)


def marker_errors(traj: HandTrajectory, truth: HandTrajectory) -> dict[str, float]:
    """Median errors of a tracked trajectory against ground truth (mm, degrees) and lost frames."""
    from manualbot.tracking.hand import rotation_angle_between

    out = {f"median_{m}_mm": float(np.nanmedian(np.linalg.norm(getattr(traj, m) - getattr(truth, m), axis=1)) * 1e3)
           for m in "BIT"}
    out["median_L_mm"] = float(np.nanmedian(np.abs(traj.finger_distance - truth.finger_distance)) * 1e3)
    out["median_orientation_deg"] = float(np.degrees(np.nanmedian(rotation_angle_between(traj.rotation, truth.rotation))))
    out["lost_frames"] = int((~traj.valid).sum())
    out["lost_percent"] = float(100.0 * (~traj.valid).mean())
    return out
