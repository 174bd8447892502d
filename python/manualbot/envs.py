"""A Gymnasium face of a task folder, for people who train learning agents (world side).

``TaskEnv(task)`` exposes the simulated scene of any task folder as a ``gymnasium.Env``:

- **observation** (``Dict``): ``rgb`` (H, W, 3) uint8 and ``depth`` (H, W) float32 metres from
  the robot's Kinect-like camera (with its sensor noise; 0 = no reading), ``joints`` (7,) rad and
  ``gripper`` (1,) m (per-finger opening);
- **action** (``Box`` (8,)): joint position targets (rad, within the joint limits) and the gripper
  opening (m), held for ``control_dt`` seconds of simulation;
- **reset(seed)** draws the appliances' and objects' placements from the folder's ranges (and
  the clutter) with that seed;
- **reward**: the fraction of the folder's checks that pass after the step; ``terminated`` when
  all pass, ``truncated`` after ``max_steps``; ``info["checks"]`` has each check's detail.

Images are resized to ``image_size`` (H, W) with OpenCV (area interpolation for colour, nearest
for depth, so depth values stay measured ones). ``render()`` returns the overview camera's view.
Needs the ``gym`` extra: ``pip install 'manualbot[gym]'``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from manualbot.errors import InvalidParameter, ModelNotFound
from manualbot.sim.backend import SimBackend
from manualbot.sim.runtime import SimWorld
from manualbot.robot.gripper import FINGER_STROKE
from manualbot.sim.scene import build_world, sample_placements
from manualbot.sim.verify import verify
from manualbot.task_folder import TaskSpec, load_task

try:
    import gymnasium as gym
    from gymnasium import spaces
except ImportError as err:  # pragma: no cover - exercised only without the extra
    raise ModelNotFound("manualbot.envs needs Gymnasium: pip install 'manualbot[gym]'") from err

MAX_IMAGE_SIDE = 640
MAX_STEPS = 100_000


class TaskEnv(gym.Env):  # type: ignore[misc]
    """A task folder's scene as a Gymnasium environment (see module doc)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, task: TaskSpec | str, *, control_dt: float = 0.1, max_steps: int = 600,
                 image_size: tuple[int, int] = (120, 160), clutter: bool = True, render_mode: str | None = None) -> None:
        self.spec_ = task if isinstance(task, TaskSpec) else load_task(task)
        if not (0.002 <= control_dt <= 2.0):
            raise InvalidParameter(f"control_dt must be in [0.002, 2] s, got {control_dt}")
        if not (1 <= max_steps <= MAX_STEPS):
            raise InvalidParameter(f"max_steps must be in [1, {MAX_STEPS}], got {max_steps}")
        h, w = (int(v) for v in image_size)
        if not (8 <= h <= MAX_IMAGE_SIDE and 8 <= w <= MAX_IMAGE_SIDE):
            raise InvalidParameter(f"image_size must be 8..{MAX_IMAGE_SIDE} px a side, got {image_size}")
        if render_mode not in (None, "rgb_array"):
            raise InvalidParameter(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.control_dt, self.max_steps, self.image_size, self.clutter = float(control_dt), int(max_steps), (h, w), clutter
        self.render_mode = render_mode
        world = build_world(self.spec_, with_arm=True, clutter=False)
        jids = [world.joint_id(j) for j in world.arm_joints]
        lo, hi = world.model.jnt_range[jids, 0].copy(), world.model.jnt_range[jids, 1].copy()
        self.action_space = spaces.Box(np.append(lo, 0.0), np.append(hi, FINGER_STROKE), dtype=np.float64)
        self.observation_space = spaces.Dict({
            "rgb": spaces.Box(0, 255, (h, w, 3), dtype=np.uint8),
            "depth": spaces.Box(0.0, 20.0, (h, w), dtype=np.float32),
            "joints": spaces.Box(lo, hi, dtype=np.float64),
            "gripper": spaces.Box(0.0, FINGER_STROKE, (1,), dtype=np.float64),
        })
        self._lo, self._hi = lo, hi
        self._sim: SimWorld | None = None
        self._robot: SimBackend | None = None
        self._steps = 0

    def _observe(self) -> dict[str, np.ndarray]:
        import cv2

        assert self._robot is not None
        rgb, depth, _ = self._robot.capture()
        h, w = self.image_size
        rgb = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
        depth = cv2.resize(depth, (w, h), interpolation=cv2.INTER_NEAREST).astype(np.float32)
        q = np.clip(self._robot.joint_positions(), self._lo, self._hi)
        g = np.clip(np.array([self._robot.gripper_opening()]), 0.0, FINGER_STROKE)
        return {"rgb": rgb, "depth": np.clip(depth, 0.0, 20.0), "joints": q, "gripper": g}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        self.close()
        placements = sample_placements(self.spec_, self.np_random)
        world = build_world(self.spec_, placements, with_arm=True, clutter=self.clutter,
                            seed=int(self.np_random.integers(0, 2**31 - 1)))
        self._sim = SimWorld(world)
        self._robot = SimBackend(self._sim, log_every=0, seed=int(self.np_random.integers(0, 2**31 - 1)))
        self._sim.step(50)  # the scene settles
        self._steps = 0
        return self._observe(), {"placements": dict(world.placements)}

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self._sim is None or self._robot is None:
            raise InvalidParameter("call reset() before step()")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (8,) or not np.all(np.isfinite(a)):
            raise InvalidParameter(f"action must be 8 finite numbers (7 joint targets in rad, gripper opening in m), got {a.shape}")
        a = np.clip(a, self.action_space.low, self.action_space.high)
        sim = self._sim
        sim.data.ctrl[sim.arm_act] = a[:7]
        sim.data.ctrl[sim.grip_act] = a[7]
        sim.step(max(1, int(round(self.control_dt / sim.dt))))
        self._steps += 1
        checks = verify(sim)
        passed = sum(c.ok for c in checks.values())
        reward = passed / len(checks)
        terminated = passed == len(checks)
        truncated = self._steps >= self.max_steps and not terminated
        info = {"checks": {k: c.to_dict() for k, c in checks.items()}, "sim_time": sim.time}
        return self._observe(), float(reward), bool(terminated), bool(truncated), info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array" or self._sim is None:
            return None
        rgb, _ = self._sim.render("overview", depth=False, width=320, height=240)
        return rgb

    def close(self) -> None:
        if self._sim is not None:
            self._sim.close()
        self._sim, self._robot = None, None


#: ``gymnasium.make("manualbot/Task-v0", task="dispensing-water")`` after ``import manualbot.envs``.
ENV_ID = "manualbot/Task-v0"
if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="manualbot.envs:TaskEnv")

__all__ = ["TaskEnv", "ENV_ID"]
