"""The robot interface every primitive skill drives: what a real robot offers, nothing more.

Joint positions, the TCP pose, following a joint trajectory, the gripper, waiting, the clock and
an RGB-D frame with its camera model. :class:`manualbot.sim.backend.SimBackend` implements it
on the simulator; a real-arm driver implements the same methods (a joint trajectory exports to
CSV/JSON/ROS 2 bag for an external controller, see :mod:`manualbot.robot.trajectory`).

Units: metres, radians, seconds; poses are world-frame 4x4 matrices.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from manualbot.robot.camera import CameraInfo
from manualbot.robot.gripper import FINGER_STROKE
from manualbot.robot.trajectory import JointTrajectory


@dataclass
class FollowResult:
    """How well a trajectory was followed: max and final joint tracking error (rad)."""

    max_error: float
    final_error: float
    duration: float


class RobotBackend(ABC):
    """The robot interface primitive skills are written against.

    ``joint_names`` are the arm's joints in command order; ``T_world_base`` is the arm base's
    calibrated pose in the world (table) frame, 4x4, metres."""

    joint_names: tuple[str, ...]
    T_world_base: np.ndarray

    @abstractmethod
    def joint_positions(self) -> np.ndarray:
        """Measured joint angles (rad)."""

    @abstractmethod
    def tcp_pose(self) -> np.ndarray:
        """Measured world-frame 4x4 pose of the TCP (grasp centre)."""

    @abstractmethod
    def follow(self, traj: JointTrajectory, settle: float = 0.3) -> FollowResult:
        """Play ``traj`` (blocking), then hold its last point for ``settle`` seconds. When the
        trajectory carries a gripper command (``traj.gripper``, m per finger, NaN = unchanged),
        the fingers are commanded along with the joints."""

    @abstractmethod
    def set_gripper(self, opening: float, timeout: float = 1.0) -> float:
        """Command each finger to ``opening`` metres from the centre line (0 = closed); wait
        until the fingers stop (or ``timeout`` s) and return the measured opening (m)."""

    @abstractmethod
    def gripper_opening(self) -> float:
        """Measured finger opening (m per finger)."""

    @abstractmethod
    def wait(self, seconds: float) -> None:
        """Hold the current command for ``seconds``."""

    @abstractmethod
    def capture(self) -> tuple[np.ndarray, np.ndarray, CameraInfo]:
        """An RGB (uint8 HxWx3) and depth (float32 HxW, metres) frame and the camera model."""

    @property
    @abstractmethod
    def time(self) -> float:
        """Robot clock (s)."""

    @property
    def gripper_max(self) -> float:
        return FINGER_STROKE
