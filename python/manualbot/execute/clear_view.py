"""Looking past the arm (robot side): when an object the robot has not seen yet is not in the
frame, the arm may be what hides it (an object drawn right under the hand). The robot then moves
the arm out of its camera's view, looks again, and moves back.

Out of view means that no point of the arm's skeleton (:meth:`IKSolver.arm_points`, sampled along
each link) projects into the image, with a margin of :data:`VIEW_MARGIN_PX` for the links'
thickness. The arm moves in joint space along the straight line from where it is towards its zero
configuration (upright for the LWA3 and most serial arms: the hand rises, away from the table),
only as far as that line first leaves the view.
"""

from __future__ import annotations

import numpy as np

from manualbot.execute import skills as sk
from manualbot.robot.camera import CameraInfo
from manualbot.robot.ik import IKSolver

VIEW_MARGIN_PX = 40.0  # a link's half thickness at the table's distance from the camera, and some
LINK_SAMPLES = 8  # points per link between two joints
CLEAR_FRACTIONS = (0.25, 0.5, 0.75, 1.0)  # of the way to the zero configuration, tried in turn


def pixels_of_arm(ik: IKSolver, q: np.ndarray, camera: CameraInfo, margin_px: float = VIEW_MARGIN_PX) -> int:
    """How many sampled points of the arm's skeleton at joint angles ``q`` project into the
    camera's image grown by ``margin_px`` (0: the arm is out of view)."""
    P = np.asarray(ik.arm_points(np.asarray(q, float)), float)
    s = np.linspace(0.0, 1.0, LINK_SAMPLES, endpoint=False)[:, None, None]
    pts = np.vstack([(P[:-1] + s * (P[1:] - P[:-1])).reshape(-1, 3), P[-1:]])
    T = np.linalg.inv(camera.T_world_camera)
    pc = pts @ T[:3, :3].T + T[:3, 3]
    ahead = pc[:, 2] > 1e-6
    z = np.where(ahead, pc[:, 2], 1.0)
    u = camera.fx * pc[:, 0] / z + camera.cx
    v = camera.fy * pc[:, 1] / z + camera.cy
    inside = ahead & (u > -margin_px) & (u < camera.width + margin_px) & (v > -margin_px) & (v < camera.height + margin_px)
    return int(inside.sum())


def out_of_view_configuration(ik: IKSolver, q_now: np.ndarray, camera: CameraInfo) -> np.ndarray | None:
    """Joint angles on the way from ``q_now`` to the zero configuration at which the arm is out
    of the camera's view (the nearest tried), or None when the arm is already out of view or no
    tried configuration is."""
    q_now = np.asarray(q_now, float)
    if pixels_of_arm(ik, q_now, camera) == 0:
        return None
    for f in CLEAR_FRACTIONS:
        q = (1.0 - f) * q_now
        if pixels_of_arm(ik, q, camera) == 0:
            return q
    return None


def move_out_of_view(ctx: sk.SkillContext, camera: CameraInfo) -> np.ndarray | None:
    """Move the arm out of the camera's view; returns the joint angles to come back to, or None
    when it did not move (already out of view, nowhere to go, or the move failed)."""
    q_back = ctx.robot.joint_positions()
    q = out_of_view_configuration(ctx.ik, q_back, camera)
    if q is None:
        return None
    r = sk.MovingToConfiguration(q, 2.0, target="the arm out of the camera's view").run(ctx)
    if not r.ok:
        sk.MovingToConfiguration(q_back, 2.0, target="back from looking past the arm").run(ctx)
        return None
    return q_back


__all__ = ["pixels_of_arm", "out_of_view_configuration", "move_out_of_view", "VIEW_MARGIN_PX"]
