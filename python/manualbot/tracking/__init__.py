"""Human demonstrations: RGB-D recordings, the glove tracker, hand trajectories, synthetic demos.

- :mod:`~manualbot.tracking.recording`: :class:`Demonstration` (folder of PNGs or a video + JSON, or NPZ).
- :mod:`~manualbot.tracking.rosbag`: ROS 1 / ROS 2 bags; :func:`load_recording` reads any format.
- :mod:`~manualbot.tracking.tracker`: :class:`GloveTracker` (OpenCV) -> :class:`HandTrajectory`.
- :mod:`~manualbot.tracking.hand`: the thesis's hand frame, axis-angle, finger distance, CSV.

The synthetic demonstrator is world side: :mod:`manualbot.sim.demonstrator`.
"""

from __future__ import annotations

from manualbot.tracking.formats import load_recording
from manualbot.tracking.hand import HandTrajectory
from manualbot.tracking.recording import Demonstration, GroundTruth, Intrinsics
from manualbot.tracking.tracker import ColorRange, GloveTracker, Markers, TrackerConfig, default_colors




__all__ = [
    "ColorRange", "Demonstration", "GloveTracker", "GroundTruth", "HandTrajectory", "Intrinsics",
    "Markers", "TrackerConfig", "default_colors", "load_recording",
]
