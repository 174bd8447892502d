"""The simulated robot: :class:`SimBackend` implements :class:`manualbot.robot.backend.RobotBackend`
(the interface every skill drives) on a :class:`~manualbot.sim.runtime.SimWorld`, with the
camera's sensor noise added in :meth:`SimBackend.capture`.

Units: metres, radians, seconds; poses are world-frame 4x4 matrices.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from manualbot.errors import ExecutionError, InvalidInput
from manualbot.robot.backend import FollowResult, RobotBackend
from manualbot.robot.camera import CameraInfo
from manualbot.robot.trajectory import JointTrajectory
from manualbot.sim.runtime import SimWorld
from manualbot.sim.sensor import NoiseModel


@dataclass
class JointLog:
    """Commanded and measured joint angles over time (for plots and the report)."""

    t: list[float] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    q_des: list[np.ndarray] = field(default_factory=list)
    tcp: list[np.ndarray] = field(default_factory=list)
    gripper: list[float] = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        if not self.t:
            return {"t": np.zeros(0), "q": np.zeros((0, 0)), "q_des": np.zeros((0, 0)), "tcp": np.zeros((0, 3)), "gripper": np.zeros(0)}
        return {"t": np.array(self.t), "q": np.array(self.q), "q_des": np.array(self.q_des), "tcp": np.array(self.tcp), "gripper": np.array(self.gripper)}


class SimBackend(RobotBackend):
    """:class:`RobotBackend` on a MuJoCo :class:`SimWorld`.

    Joint position servos are commanded every physics step with a velocity feed-forward
    (``q_des + damping/kp * qd_des``) so the arm tracks without lag.

    Args:
        sim: the running world (must contain the arm).
        log_every: record the joint log every this many physics steps (0 = never).
        on_step: optional callback ``f(backend)`` called at every logged step (e.g. for video).
        noise: the camera's noise (default Kinect-like :class:`~manualbot.sim.sensor.NoiseModel`;
            None for clean frames), drawn from ``seed``.
    """

    def __init__(self, sim: SimWorld, log_every: int = 10, on_step: Callable[[SimBackend], None] | None = None,
                 noise: NoiseModel | None = NoiseModel(), seed: int = 0) -> None:
        if not sim.world.has_arm:
            raise InvalidInput("SimBackend needs a world built with_arm=True")
        self.sim = sim
        self.joint_names = sim.world.arm_joints
        m = sim.model
        self._kp = m.actuator_gainprm[sim.arm_act, 0].copy()
        self._damp = m.dof_damping[sim.arm_dofadr].copy()
        self._ff = self._damp / self._kp
        self._tcp = sim.world.site_id("tcp")
        self.log_every = int(log_every)
        self.log = JointLog()
        self.on_step = on_step
        self._step_count = 0
        self._q_cmd = sim.data.ctrl[sim.arm_act].copy()
        w = sim.world
        self._grip_dof = m.jnt_dofadr[[w.joint_id(a.removesuffix("_servo")) for a in w.gripper_actuators]]
        jids = [w.joint_id(j) for j in self.joint_names]
        self._lo, self._hi = m.jnt_range[jids, 0].copy(), m.jnt_range[jids, 1].copy()
        self.noise = noise
        self._rng = np.random.default_rng([seed, 0x6B69])
        self.T_world_base = sim.world.T_world_base.copy()  # the arm's calibration, as a real robot knows it

    # ---- measurements -------------------------------------------------------------------------
    def joint_positions(self) -> np.ndarray:
        return self.sim.data.qpos[self.sim.arm_qadr].copy()

    def tcp_pose(self) -> np.ndarray:
        return self.sim.site_pose("tcp")

    def gripper_opening(self) -> float:
        return float(np.mean(self.sim.data.qpos[self.sim.grip_qadr]))

    @property
    def time(self) -> float:
        return self.sim.time

    def capture(self) -> tuple[np.ndarray, np.ndarray, CameraInfo]:
        rgb, depth = self.sim.render()
        assert depth is not None
        if self.noise is not None:
            rgb, depth_mm = self.noise.apply(rgb, depth, self._rng)
            depth = depth_mm.astype(np.float32) * np.float32(0.001)
        return rgb, depth, self.sim.world.camera

    # ---- commands -----------------------------------------------------------------------------
    def _step(self, q_cmd: np.ndarray | None = None) -> None:
        d = self.sim.data
        if q_cmd is not None:
            d.ctrl[self.sim.arm_act] = q_cmd
        self.sim.step(1)
        self._step_count += 1
        if self.log_every and self._step_count % self.log_every == 0:
            self.log.t.append(self.sim.time)
            self.log.q.append(self.joint_positions())
            self.log.q_des.append(self._q_cmd.copy())
            self.log.tcp.append(d.site_xpos[self._tcp].copy())
            self.log.gripper.append(self.gripper_opening())
            if self.on_step is not None:
                self.on_step(self)

    def follow(self, traj: JointTrajectory, settle: float = 0.3) -> FollowResult:
        if traj.joint_names != self.joint_names:
            raise InvalidInput(f"trajectory joints {traj.joint_names} differ from the robot's {self.joint_names}")
        if np.any(traj.q < self._lo - 1e-6) or np.any(traj.q > self._hi + 1e-6):
            raise ExecutionError(f"trajectory {traj.label!r} leaves the joint limits")
        dt = self.sim.dt
        n = max(1, int(np.ceil(traj.duration / dt)))
        ts = traj.t[0] + np.arange(1, n + 1) * dt
        q_des = traj.sample(ts)
        qd_des = np.gradient(q_des, dt, axis=0) if n > 2 else np.zeros_like(q_des)
        cmd = q_des + self._ff * qd_des
        grip = None
        if traj.gripper is not None and np.any(np.isfinite(traj.gripper)):
            g = np.asarray(traj.gripper, float)
            held = np.maximum.accumulate(np.where(np.isfinite(g), np.arange(len(g)), 0))  # NaN = the last command stands
            g = np.clip(np.where(np.isfinite(g[held]), g[held], self.gripper_opening()), 0.0, self.gripper_max)
            grip = np.interp(ts, traj.t, g)
        errs = np.empty(n)
        for i in range(n):
            self._q_cmd = q_des[i]
            if grip is not None:
                self.sim.data.ctrl[self.sim.grip_act] = grip[i]
            self._step(cmd[i])
            errs[i] = float(np.max(np.abs(self.sim.data.qpos[self.sim.arm_qadr] - q_des[i])))
        self._q_cmd = traj.q[-1].copy()
        self.wait(settle)
        final = float(np.max(np.abs(self.joint_positions() - traj.q[-1])))
        return FollowResult(float(errs.max(initial=0.0)), final, traj.duration)

    def set_gripper(self, opening: float, timeout: float = 1.0) -> float:
        if not (0.0 <= opening <= self.gripper_max):
            raise InvalidInput(f"gripper opening must be in [0, {self.gripper_max}] m, got {opening}")
        d = self.sim.data
        d.ctrl[self.sim.grip_act] = opening
        steps = int(timeout / self.sim.dt)
        still = 0
        for _ in range(steps):
            self._step(self._q_cmd)
            v = float(np.max(np.abs(d.qvel[self._grip_dof])))
            still = still + 1 if v < 2e-3 else 0
            if still > 40:
                break
        return self.gripper_opening()

    def wait(self, seconds: float) -> None:
        for _ in range(int(round(seconds / self.sim.dt))):
            self._step(self._q_cmd)


__all__ = ["RobotBackend", "SimBackend", "FollowResult", "JointLog"]
