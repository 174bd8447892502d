"""The embedded default demonstration: a reach-and-grasp hand movement the project generates.

It stands in for a recorded demonstration wherever one is not given (``manualbot demo``): the
hand (point B) reaches from its rest pose to a cup on the table in a minimum-jerk movement that
lifts over the table edge, the hand frame turns about a blending axis, and the fingers close on
the cup near the end. Columns follow the thesis's Table 3.1 (position, orientation axis + angle,
finger distance), in metres and radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

COLUMNS = ("x", "y", "z", "ox", "oy", "oz", "angle", "dist")
UNITS = "x, y, z, dist [m]; ox, oy, oz [unit axis]; angle [rad]"


@dataclass(frozen=True)
class ReachDemonstration:
    """Time ``t`` (N,) in seconds and samples ``Y`` (N, 8) with :data:`COLUMNS`."""

    t: NDArray[np.float64]
    Y: NDArray[np.float64]
    columns: tuple[str, ...] = COLUMNS
    units: str = UNITS


def _min_jerk(u: NDArray[np.float64]) -> NDArray[np.float64]:
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def reach_demonstration(
    duration: float = 4.0,
    rate: float = 30.0,
    start: tuple[float, float, float] = (0.30, -0.35, 0.25),
    goal: tuple[float, float, float] = (0.55, 0.05, 0.12),
    lift: float = 0.06,
    open_width: float = 0.09,
    grasp_width: float = 0.065,
) -> ReachDemonstration:
    """A deterministic reach to ``goal`` (robot frame, metres) sampled at ``rate`` Hz, like the
    Kinect demonstrations of the thesis (30 Hz)."""
    n = int(round(duration * rate)) + 1
    t = np.linspace(0.0, duration, n)
    u = t / duration
    s = _min_jerk(u)
    p0, p1 = np.asarray(start), np.asarray(goal)
    pos = p0 + s[:, None] * (p1 - p0)
    pos[:, 2] += lift * np.sin(np.pi * s) ** 2  # over the table edge and down onto the cup
    axis0, axis1 = np.array([0.0, 0.0, 1.0]), np.array([0.3, 0.4, 0.866])
    axis = axis0 + s[:, None] * (axis1 - axis0)
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = 0.4 + 0.7 * s
    # Fingers close between 70 % and 95 % of the movement.
    close = _min_jerk(np.clip((u - 0.70) / 0.25, 0.0, 1.0))
    dist = open_width + (grasp_width - open_width) * close
    Y = np.column_stack([pos, axis, angle, dist])
    return ReachDemonstration(t=t, Y=Y)
