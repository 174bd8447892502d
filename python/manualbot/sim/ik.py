"""Inverse kinematics for the simulated arm: the project's IK (``manualbot.kinematics``) mapped
onto the scene's frames, with a MuJoCo-Jacobian solver as a cross-check and fallback.

Both solvers take **world-frame TCP poses** (4x4, the scene's ``"tcp"`` site: the grasp centre
between the fingers) and return joint angles (rad) in the order of ``World.arm_joints``.

- :class:`KinematicsIK` calls ``Arm.lwa3().ik_path(Ts, q_start)`` of ``manualbot.kinematics``
  (the LWA3 model of ``crates/ik`` that the scene's arm is generated from). The fixed transform
  between that model's tool frame and the scene's flange is measured once from forward
  kinematics, and :meth:`KinematicsIK.check_agreement` verifies that the IK model and the
  simulation agree (max position/rotation difference over random joint angles).
- :class:`MujocoIK` solves by damped least squares on the simulation model's own site Jacobian
  (``mj_jacSite``), with a null-space pull towards a rest posture; each iteration is a handful of
  vectorised numpy calls.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

import manualbot.sim  # noqa: F401
from manualbot.errors import InvalidInput, Unreachable
from manualbot.robot.gripper import TCP_OFFSET
from manualbot.robot.ik import IKSolver
from manualbot.sim.scene import World

import mujoco


def _check_poses(Ts: np.ndarray) -> np.ndarray:
    Ts = np.asarray(Ts, dtype=float)
    if Ts.ndim == 2:
        Ts = Ts[None]
    if Ts.ndim != 3 or Ts.shape[1:] != (4, 4) or not np.all(np.isfinite(Ts)):
        raise InvalidInput(f"poses must be finite (N, 4, 4) matrices, got shape {Ts.shape}")
    return Ts


def rot_error(R_target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector (rad) taking ``R`` to ``R_target`` (world frame)."""
    dR = R_target @ R.T
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, dR.ravel())
    v = np.zeros(3)
    mujoco.mju_quat2Vel(v, q, 1.0)
    return v


class MujocoIK:
    """Damped-least-squares IK on the simulation model (cross-check and fallback solver).

    Args:
        world: a world with the arm.
        rest: null-space rest posture (rad); default the world's home posture.
        tol_pos: position tolerance (m); tol_rot: rotation tolerance (rad).
    """

    name = "mujoco-dls"

    def __init__(self, world: World, rest: np.ndarray | None = None, tol_pos: float = 5e-4, tol_rot: float = 5e-3,
                 max_iter: int = 200) -> None:
        if not world.has_arm:
            raise InvalidInput("MujocoIK needs a world built with_arm=True")
        self.world = world
        self.model = world.model
        self.data = mujoco.MjData(world.model)
        m = self.model
        jids = [world.joint_id(j) for j in world.arm_joints]
        self.qadr = np.array([m.jnt_qposadr[j] for j in jids])
        self.dofadr = np.array([m.jnt_dofadr[j] for j in jids])
        self.lower = np.array([m.jnt_range[j, 0] for j in jids])
        self.upper = np.array([m.jnt_range[j, 1] for j in jids])
        self.site = world.site_id("tcp")
        self.rest = np.asarray(world.arm_home if rest is None else rest, dtype=float)
        self.tol_pos, self.tol_rot, self.max_iter = tol_pos, tol_rot, max_iter
        self._jp = np.zeros((3, m.nv))
        self._jr = np.zeros((3, m.nv))

    def fk(self, q: np.ndarray) -> np.ndarray:
        self.data.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)  # cdof, needed by mj_jacSite
        T = np.eye(4)
        T[:3, :3] = self.data.site_xmat[self.site].reshape(3, 3)
        T[:3, 3] = self.data.site_xpos[self.site]
        return T

    def solve(self, T: np.ndarray, q0: np.ndarray) -> tuple[np.ndarray, float, float]:
        """One pose from seed ``q0``: returns (q, position error m, rotation error rad)."""
        q = np.clip(np.asarray(q0, dtype=float).copy(), self.lower, self.upper)
        ep = er = math.inf
        for _ in range(self.max_iter):
            Tc = self.fk(q)
            dp = T[:3, 3] - Tc[:3, 3]
            dr = rot_error(T[:3, :3], Tc[:3, :3])
            ep, er = float(np.linalg.norm(dp)), float(np.linalg.norm(dr))
            if ep < self.tol_pos and er < self.tol_rot:
                break
            mujoco.mj_jacSite(self.model, self.data, self._jp, self._jr, self.site)
            J = np.vstack([self._jp[:, self.dofadr], self._jr[:, self.dofadr]])
            w = np.array([1.0, 1.0, 1.0, 0.3, 0.3, 0.3])  # rotation weighted as 0.3 m per rad
            Jw = w[:, None] * J
            lam = 1e-4 + 1e-2 * min(1.0, ep / 0.05)  # damping shrinks near the solution
            Jpinv = Jw.T @ np.linalg.inv(Jw @ Jw.T + lam * np.eye(6))
            dq = Jpinv @ (w * np.concatenate([dp, dr]))
            # null-space pull towards the rest posture
            dq = dq + (np.eye(len(q)) - Jpinv @ Jw) @ (0.02 * (self.rest - q))
            step = float(np.max(np.abs(dq)))
            if step > 0.3:
                dq *= 0.3 / step
            q = np.clip(q + dq, self.lower, self.upper)
        return q, ep, er

    def solve_pose(self, T: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
        T = _check_poses(T)[0]
        best: tuple[float, np.ndarray] | None = None
        for seed in (np.asarray(q_ref, dtype=float), self.rest):
            q, ep, er = self.solve(T, seed)
            if ep <= 2e-3 and er <= 2e-2:
                return q
            if best is None or ep < best[0]:
                best = (ep, q)
        assert best is not None
        raise Unreachable(f"TCP pose at ({T[0, 3]:.3f}, {T[1, 3]:.3f}, {T[2, 3]:.3f}) m is out of reach (residual {best[0] * 1000:.1f} mm)")

    def ik_path(self, Ts: np.ndarray, q_start: np.ndarray) -> np.ndarray:
        Ts = _check_poses(Ts)
        out = np.empty((len(Ts), len(self.qadr)))
        q = np.asarray(q_start, dtype=float)
        for i, T in enumerate(Ts):
            q, ep, er = self.solve(T, q)
            if ep > 2e-3 or er > 2e-2:
                raise Unreachable(
                    f"TCP pose {i} at ({T[0, 3]:.3f}, {T[1, 3]:.3f}, {T[2, 3]:.3f}) m is out of reach "
                    f"(residual {ep * 1000:.1f} mm, {math.degrees(er):.1f} deg)"
                )
            out[i] = q
        return out


class KinematicsIK:
    """``manualbot.kinematics.Arm`` IK expressed in the scene's world/TCP frames.

    The arm model's tool frame ``A`` and the scene's TCP site differ by a fixed transform
    ``X = T_tcp_A`` measured at the home posture; world TCP targets are converted with
    ``T_base_A = inv(T_world_base) @ T_world_tcp @ X``.
    """

    name = "manualbot.kinematics"

    def __init__(self, world: World, arm: Any) -> None:
        if not world.has_arm:
            raise InvalidInput("KinematicsIK needs a world built with_arm=True")
        self.world = world
        self.arm = arm
        self._sim = MujocoIK(world)
        q0 = np.asarray(world.arm_home, dtype=float)
        T_world_A = world.T_world_base @ np.asarray(arm.fk(q0), dtype=float)
        self.X = np.linalg.inv(self._sim.fk(q0)) @ T_world_A
        self._Xinv = np.linalg.inv(self.X)
        self._base_inv = np.linalg.inv(world.T_world_base)

    def fk(self, q: np.ndarray) -> np.ndarray:
        return self.world.T_world_base @ np.asarray(self.arm.fk(np.asarray(q, dtype=float)), dtype=float) @ self._Xinv

    def solve_pose(self, T: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
        T = _check_poses(T)[0]
        return np.asarray(self.arm.ik(self._base_inv @ T @ self.X, q_ref=np.asarray(q_ref, dtype=float)), dtype=float)

    def ik_path(self, Ts: np.ndarray, q_start: np.ndarray) -> np.ndarray:
        Ts = _check_poses(Ts)
        targets = self._base_inv[None] @ Ts @ self.X[None]
        path = self.arm.ik_path(targets, np.asarray(q_start, dtype=float))
        if hasattr(path, "check"):  # manualbot.kinematics.JointPath: raises Unreachable
            path.check()
            path = path.q
        q = np.asarray(path, dtype=float)
        if q.shape != (len(Ts), len(self.world.arm_joints)):
            raise Unreachable(f"IK returned shape {q.shape} for {len(Ts)} poses")
        return q

    def check_agreement(self, n: int = 50, seed: int = 0) -> tuple[float, float]:
        """Max (position m, rotation rad) difference between the IK model's and the simulation's
        forward kinematics over ``n`` random joint vectors within the limits."""
        rng = np.random.default_rng(seed)
        lo, hi = self._sim.lower, self._sim.upper
        ep = er = 0.0
        for _ in range(n):
            q = rng.uniform(lo, hi)
            A, B = self.fk(q), self._sim.fk(q)
            ep = max(ep, float(np.linalg.norm(A[:3, 3] - B[:3, 3])))
            er = max(er, float(np.linalg.norm(rot_error(A[:3, :3], B[:3, :3]))))
        return ep, er


def make_ik(world: World, prefer: str = "kinematics") -> IKSolver:
    """The project IK (``manualbot.kinematics``) when it is importable and agrees with the
    simulation to 1 mm / 0.1 deg, else :class:`MujocoIK`. ``prefer="mujoco"`` forces the latter."""
    if prefer == "kinematics":
        try:
            from manualbot.kinematics import Arm

            ik = KinematicsIK(world, Arm.lwa3(tool_length=TCP_OFFSET))
            ep, er = ik.check_agreement(n=20)
            if ep < 1e-3 and er < math.radians(0.1):
                return ik
        except (ImportError, AttributeError):
            pass
    return MujocoIK(world)


__all__ = ["MujocoIK", "KinematicsIK", "make_ik", "rot_error"]
