"""Inverse kinematics for the simulated arm: the project's IK (``manualbot.kinematics``, the
``crates/ik`` solvers) mapped onto the scene's frames.

The scene's arm is generated from a :class:`manualbot.kinematics.Arm` (``sim.scene.chain_from_arm``),
so the IK model and the simulation are the same chain; :class:`KinematicsIK` takes **world-frame
TCP poses** (4x4, the scene's ``"tcp"`` site: the grasp centre between the fingers) and returns
joint angles (rad) in the order of ``World.arm_joints``. The fixed transform between the model's
tool frame and the scene's TCP site is measured once from forward kinematics, and
:meth:`KinematicsIK.check_agreement` compares the model's forward kinematics with the
simulation's (MuJoCo's ``mj_kinematics``: the world side may read the simulator).
"""

from __future__ import annotations

import math

import numpy as np

import manualbot.sim  # noqa: F401  (the GL back end before mujoco loads)
from manualbot.errors import InternalError, InvalidInput, Unreachable
from manualbot.kinematics import Arm, matrix_to_quaternion
from manualbot.robot.gripper import TCP_OFFSET
from manualbot.robot.ik import IKSolver
from manualbot.sim.scene import World

import mujoco


LIMIT_SLACK = 0.02  # rad: how far past a joint limit a measured joint angle is still taken as at the limit


def _check_poses(Ts: np.ndarray) -> np.ndarray:
    Ts = np.asarray(Ts, dtype=float)
    if Ts.ndim == 2:
        Ts = Ts[None]
    if Ts.ndim != 3 or Ts.shape[1:] != (4, 4) or not np.all(np.isfinite(Ts)):
        raise InvalidInput(f"poses must be finite (N, 4, 4) matrices, got shape {Ts.shape}")
    return Ts


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """The angle (rad) of the rotation between two orientations."""
    w = float(matrix_to_quaternion(R_a @ R_b.T)[0])  # w >= 0
    return 2.0 * math.acos(min(1.0, w))


class SimulatedFK:
    """The simulation's own forward kinematics of the TCP site (world frame), for checks."""

    def __init__(self, world: World) -> None:
        if not world.has_arm:
            raise InvalidInput("the simulated arm's kinematics need a world built with_arm=True")
        m = world.model
        jids = [world.joint_id(j) for j in world.arm_joints]
        self.model, self.data = m, mujoco.MjData(m)
        self.qadr = np.array([m.jnt_qposadr[j] for j in jids])
        self.lower = np.array([m.jnt_range[j, 0] for j in jids])
        self.upper = np.array([m.jnt_range[j, 1] for j in jids])
        self.site = world.site_id("tcp")

    def fk(self, q: np.ndarray) -> np.ndarray:
        self.data.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.model, self.data)
        T = np.eye(4)
        T[:3, :3] = self.data.site_xmat[self.site].reshape(3, 3)
        T[:3, 3] = self.data.site_xpos[self.site]
        return T


class KinematicsIK:
    """``manualbot.kinematics.Arm`` IK expressed in the scene's world/TCP frames.

    The arm model's tool frame ``A`` and the scene's TCP site differ by a fixed transform
    ``X = T_tcp_A`` measured at the home posture; world TCP targets are converted with
    ``T_base_A = inv(T_world_base) @ T_world_tcp @ X``.
    """

    name = "manualbot.kinematics"

    def __init__(self, world: World, arm: Arm) -> None:
        if arm.n_joints != len(world.arm_joints):
            raise InternalError(f"the IK model has {arm.n_joints} joints, the simulated arm {len(world.arm_joints)}: "
                                "pass the Arm the scene was built from")
        self.world = world
        self.arm = arm
        self.sim = SimulatedFK(world)
        q0 = np.asarray(world.arm_home, dtype=float)
        T_world_A = world.T_world_base @ np.asarray(arm.fk(q0), dtype=float)
        self.X = np.linalg.inv(self.sim.fk(q0)) @ T_world_A
        self._Xinv = np.linalg.inv(self.X)
        self._base_inv = np.linalg.inv(world.T_world_base)

    def fk(self, q: np.ndarray) -> np.ndarray:
        return self.world.T_world_base @ np.asarray(self.arm.fk(np.asarray(q, dtype=float)), dtype=float) @ self._Xinv

    def arm_points(self, q: np.ndarray) -> np.ndarray:
        F = np.asarray(self.arm.link_frames(np.asarray(q, dtype=float)), dtype=float)
        P = F[:, :3, 3] @ self.world.T_world_base[:3, :3].T + self.world.T_world_base[:3, 3]
        return np.vstack([P, self.fk(q)[:3, 3]])

    def solve_pose(self, T: np.ndarray, q_ref: np.ndarray | None) -> np.ndarray:
        T = _check_poses(T)[0]
        ref = None if q_ref is None else np.asarray(q_ref, dtype=float)
        return np.asarray(self.arm.ik(self._base_inv @ T @ self.X, q_ref=ref), dtype=float)

    def ik_path(self, Ts: np.ndarray, q_start: np.ndarray) -> np.ndarray:
        Ts = _check_poses(Ts)
        q0 = np.asarray(q_start, dtype=float)
        lo, hi = self.arm.limits
        if q0.shape == lo.shape and np.all(q0 >= lo - LIMIT_SLACK) and np.all(q0 <= hi + LIMIT_SLACK):
            q0 = np.clip(q0, lo, hi)  # measured a little past a limit (the servo presses on it): start at the limit
        path = self.arm.ik_path(self._base_inv[None] @ Ts @ self.X[None], q0)
        path.check()  # raises Unreachable naming the pose
        q = np.asarray(path.q, dtype=float)
        if q.shape != (len(Ts), len(self.world.arm_joints)):
            raise Unreachable(f"IK returned shape {q.shape} for {len(Ts)} poses")
        return q

    def check_agreement(self, n: int = 50, seed: int = 0) -> tuple[float, float]:
        """Max (position m, rotation rad) difference between the IK model's and the simulation's
        forward kinematics over ``n`` random joint vectors within the limits."""
        rng = np.random.default_rng(seed)
        ep = er = 0.0
        for _ in range(n):
            q = rng.uniform(self.sim.lower, self.sim.upper)
            A, B = self.fk(q), self.sim.fk(q)
            ep = max(ep, float(np.linalg.norm(A[:3, 3] - B[:3, 3])))
            er = max(er, rotation_angle(A[:3, :3], B[:3, :3]))
        return ep, er


def make_ik(world: World, arm: Arm | None = None) -> IKSolver:
    """The project IK for the scene's arm (default the LWA3 with the gripper's TCP offset, the
    arm the default scene is built from). Raises :class:`~manualbot.errors.InternalError` when
    the model and the simulation disagree by more than 1 mm / 0.1 deg (the scene was built from
    another arm)."""
    ik = KinematicsIK(world, arm if arm is not None else Arm.lwa3(tool_length=TCP_OFFSET))
    ep, er = ik.check_agreement(n=20)
    if ep > 1e-3 or er > math.radians(0.1):
        raise InternalError(f"the IK model and the simulated arm disagree by {ep * 1000:.2f} mm / {math.degrees(er):.3f} deg: "
                            "pass make_ik the Arm the scene was built from")
    return ik


__all__ = ["KinematicsIK", "SimulatedFK", "make_ik", "rotation_angle"]
