"""The robot's RGB-D camera model: pinhole intrinsics and the camera's pose in the world.

A real robot is given these by its driver (ROS ``sensor_msgs/CameraInfo`` and a calibrated
``T_world_camera``); the simulator fills them from its scene. Units: pixels and metres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class CameraInfo:
    """A pinhole RGB-D camera of the scene (OpenCV optical frame, pixels, metres)."""

    name: str
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    T_world_camera: np.ndarray  # (4, 4), optical frame: x right, y down, z forward

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fovy_deg(self) -> float:
        """Vertical field of view in degrees (MuJoCo's camera parameter)."""
        return math.degrees(2.0 * math.atan(self.height / (2.0 * self.fy)))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready intrinsics (the demonstration-recording convention)."""
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "T_world_camera": self.T_world_camera.tolist(),
        }


def look_at(eye: Sequence[float], target: Sequence[float], up: Sequence[float] = (0, 0, 1)) -> np.ndarray:
    """4x4 OpenCV-optical camera pose at ``eye`` looking at ``target`` (image up ~ ``up``)."""
    eye_a, tgt = np.asarray(eye, float), np.asarray(target, float)
    z = tgt - eye_a
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, np.array([1.0, 0.0, 0.0]))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye_a
    return T
