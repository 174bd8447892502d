"""What the skills need of an inverse-kinematics solver (world-frame TCP poses <-> joint angles).

The solvers live with the arm's model (:mod:`manualbot.sim.ik` maps the project IK of
``crates/ik`` onto the scene's frames); the robot side sees only this protocol.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class IKSolver(Protocol):
    """Maps world-frame TCP poses to joint angles."""

    name: str

    def ik_path(self, Ts: np.ndarray, q_start: np.ndarray) -> np.ndarray:
        """(N, 4, 4) TCP poses -> (N, n) joint angles, continuous from ``q_start``.

        Raises ``Unreachable`` when a pose cannot be reached within the joint limits.
        """
        ...

    def fk(self, q: np.ndarray) -> np.ndarray:
        """World-frame TCP pose (4x4) at joint angles ``q``."""
        ...

    def arm_points(self, q: np.ndarray) -> np.ndarray:
        """(K, 3) world positions (m) of the arm's joints, from its base to the TCP, at joint
        angles ``q``: the arm's skeleton, e.g. to tell whether it stands in a camera's view."""
        ...

    def solve_pose(self, T: np.ndarray, q_ref: np.ndarray | None) -> np.ndarray:
        """One TCP pose -> joint angles near ``q_ref`` (no continuity requirement); without
        ``q_ref``, in the solver's preferred posture (a redundant arm's elbow up).

        Raises ``Unreachable`` when the pose cannot be reached within the joint limits.
        """
        ...
