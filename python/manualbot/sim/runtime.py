"""A running simulation: physics stepping plus the appliances' logic and RGB-D rendering.

:class:`SimWorld` wraps a :class:`~manualbot.sim.scene.World` with its ``mujoco.MjData`` and
adds what MJCF cannot express:

- **spring keys** (Lock/Unlock, Push, the microwave button): pressed while the key's slide joint
  is beyond ``KEY_PRESSED_FRACTION`` of its travel; each new press is counted.
- **lock latch**: the thermos pot starts locked; every press of the Lock/Unlock key toggles it.
- **water**: flows from the spout at ``flow_rate`` (m^3/s) only while the pot is unlocked and
  the Push key is held down. The falling stream is the vertical line below the outlet; the volume
  goes into the cup when that line passes through the cup's opening (cup upright within 20 deg,
  rim below the outlet), otherwise it counts as spilled. ``water_in_cup`` is measured in m^3
  (``* 1e6`` for millilitres) and drawn as the water level inside the cup.
- **microwave latch**: the door is held shut by an equality constraint until the door-release
  button is pressed; then it pops ajar and can be pulled open by its handle.

Rendering: :meth:`SimWorld.render` returns an RGB uint8 image and a planar depth image in metres
from the scene's Kinect-like camera (or any named camera).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import manualbot.sim  # noqa: F401  (GL back-end selection)
from manualbot.errors import InvalidInput, ModelNotFound
from manualbot.sim.scene import (
    CUP_HEIGHT,
    CUP_RADIUS,
    CUP_WALL,
    KEY_PRESSED_FRACTION,
    KEY_TRAVEL,
    SPOUT_HEIGHT,
    World,
)

import mujoco

CUP_CAPACITY = math.pi * (CUP_RADIUS - CUP_WALL) ** 2 * (CUP_HEIGHT - CUP_WALL)  # m^3


@dataclass
class KeyState:
    """A spring key's state: currently down, and how many separate presses were seen."""

    pressed: bool = False
    presses: int = 0
    max_depth: float = 0.0  # deepest travel seen (m)


@dataclass
class ApplianceState:
    """The appliances' logical state (everything not in ``MjData``)."""

    locked: bool = True
    keys: dict[str, KeyState] = field(default_factory=dict)
    water_in_cup: float = 0.0  # m^3
    water_spilled: float = 0.0  # m^3
    flowing: bool = False
    flow_time: float = 0.0  # s water ran
    door_latched: bool = True

    def to_dict(self) -> dict[str, Any]:
        return {
            "locked": self.locked,
            "keys": {k: {"pressed": v.pressed, "presses": v.presses, "max_depth_m": v.max_depth} for k, v in self.keys.items()},
            "water_in_cup_ml": self.water_in_cup * 1e6,
            "water_spilled_ml": self.water_spilled * 1e6,
            "flow_time_s": self.flow_time,
            "door_latched": self.door_latched,
        }


class SimWorld:
    """A world being simulated.

    Args:
        world: the compiled scene.
        flow_rate: water flow while dispensing (m^3/s; default 30 ml/s, a thermos pot's pump).
    """

    def __init__(self, world: World, flow_rate: float = 30e-6) -> None:
        self.world = world
        self.model = world.model
        self.data = mujoco.MjData(self.model)
        self.flow_rate = float(flow_rate)
        m = self.model
        self._key_qadr: dict[str, int] = {}
        for role in ("lock_key", "push_key", "microwave_button"):
            if role not in world.appliance_joints:  # a layout without the thermos pot
                continue
            jid = world.joint_id(world.appliance_joints[role])
            self._key_qadr[role] = int(m.jnt_qposadr[jid])
        self._door_qadr = int(m.jnt_qposadr[world.joint_id(world.appliance_joints["door"])])
        self._door_dofadr = int(m.jnt_dofadr[world.joint_id(world.appliance_joints["door"])])
        self._cup_qadr = int(m.jnt_qposadr[world.joint_id(world.appliance_joints["cup"])])
        self._latch_eq = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "door_latch"))
        self._spout_site = world.site_id("spout") if "spout" in world.sites else -1
        self._rim_site = world.site_id("cup_rim")
        self._stream_geom = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "water_stream"))
        self._water_geom = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "cup_water"))
        self._water_size0 = m.geom_size[self._water_geom].copy()
        self._water_pos0 = m.geom_pos[self._water_geom].copy()
        self._renderers: dict[tuple[int, int], Any] = {}
        if world.has_arm:
            self.arm_qadr = np.array([m.jnt_qposadr[world.joint_id(j)] for j in world.arm_joints])
            self.arm_dofadr = np.array([m.jnt_dofadr[world.joint_id(j)] for j in world.arm_joints])
            self.arm_act = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in world.arm_actuators])
            self.grip_act = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in world.gripper_actuators])
            fj = [world.joint_id(a.removesuffix("_servo")) for a in world.gripper_actuators]
            self.grip_qadr = np.array([m.jnt_qposadr[j] for j in fj])
        self.state = ApplianceState()
        self.reset()

    # ---- state ----------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the initial state: arm at home, gripper open, pot locked, door latched."""
        mujoco.mj_resetData(self.model, self.data)
        if self.world.has_arm:
            self.data.qpos[self.arm_qadr] = self.world.arm_home
            self.data.ctrl[self.arm_act] = self.world.arm_home
            self.data.qpos[self.grip_qadr] = self.model.actuator_ctrlrange[self.grip_act, 1]
            self.data.ctrl[self.grip_act] = self.model.actuator_ctrlrange[self.grip_act, 1]
        self.data.eq_active[self._latch_eq] = 1
        self.state = ApplianceState(keys={k: KeyState() for k in self._key_qadr})
        mujoco.mj_forward(self.model, self.data)
        self._update_visuals()

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return float(self.data.time)

    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep)

    def site_pose(self, role: str) -> np.ndarray:
        """4x4 world pose of the site playing ``role``."""
        sid = self.world.site_id(role)
        T = np.eye(4)
        T[:3, :3] = self.data.site_xmat[sid].reshape(3, 3)
        T[:3, 3] = self.data.site_xpos[sid]
        return T

    def cup_pose(self) -> np.ndarray:
        """4x4 world pose of the cup's centre."""
        return self.site_pose("cup")

    def door_angle(self) -> float:
        """Microwave door opening angle (rad, 0 = shut)."""
        return float(self.data.qpos[self._door_qadr])

    def key_depth(self, role: str) -> float:
        """How far a key is pushed in (m)."""
        if role not in self._key_qadr:
            raise InvalidInput(f"unknown key {role!r}; known: {sorted(self._key_qadr)}")
        return float(self.data.qpos[self._key_qadr[role]])

    # ---- stepping ---------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` steps, updating the appliances after each."""
        for _ in range(int(n)):
            mujoco.mj_step(self.model, self.data)
            self._appliances()
        self._update_visuals()

    def _appliances(self) -> None:
        st = self.state
        threshold = KEY_PRESSED_FRACTION * KEY_TRAVEL
        for role, adr in self._key_qadr.items():
            depth = float(self.data.qpos[adr])
            ks = st.keys[role]
            ks.max_depth = max(ks.max_depth, depth)
            down = depth > threshold
            if down and not ks.pressed:
                ks.presses += 1
                if role == "lock_key":
                    st.locked = not st.locked
                elif role == "microwave_button" and st.door_latched:
                    st.door_latched = False
                    self.data.eq_active[self._latch_eq] = 0
                    self.data.qvel[self._door_dofadr] = 1.2  # the door pops ajar
            # hysteresis: released once back above half the threshold
            ks.pressed = down or (ks.pressed and depth > 0.5 * threshold)
        st.flowing = "push_key" in st.keys and (not st.locked) and st.keys["push_key"].pressed
        if st.flowing:
            dv = self.flow_rate * self.dt
            st.flow_time += self.dt
            if self._stream_hits_cup():
                st.water_in_cup = min(st.water_in_cup + dv, CUP_CAPACITY)
                if st.water_in_cup >= CUP_CAPACITY:
                    st.water_spilled += dv
            else:
                st.water_spilled += dv

    def _stream_hits_cup(self) -> bool:
        spout = self.data.site_xpos[self._spout_site]
        rim = self.data.site_xpos[self._rim_site]
        R = self.data.site_xmat[self._rim_site].reshape(3, 3)
        upright = R[2, 2] > math.cos(math.radians(20.0))
        below = rim[2] < spout[2] - 0.002
        horiz = math.hypot(spout[0] - rim[0], spout[1] - rim[1])
        return bool(upright and below and horiz < CUP_RADIUS - CUP_WALL - 0.004)

    def _update_visuals(self) -> None:
        if self._stream_geom < 0:
            return
        m = self.model
        m.geom_rgba[self._stream_geom, 3] = 0.6 if self.state.flowing else 0.0
        if self.state.flowing:
            # stream from the outlet down to the cup's water surface / the table
            top = SPOUT_HEIGHT
            bottom = 0.0
            if self._stream_hits_cup():
                bottom = float(self.data.site_xpos[self._rim_site][2]) - CUP_HEIGHT + self._level()
            half = max((top - bottom) / 2, 1e-3)
            m.geom_size[self._stream_geom, 1] = half
            m.geom_pos[self._stream_geom, 2] = top - half
        level = self._level()
        m.geom_size[self._water_geom, 1] = max(level / 2, 0.0005)
        m.geom_pos[self._water_geom, 2] = self._water_pos0[2] + max(level / 2, 0.0005) - 0.0005 + CUP_WALL

    def _level(self) -> float:
        return self.state.water_in_cup / (math.pi * (CUP_RADIUS - CUP_WALL) ** 2)

    # ---- rendering --------------------------------------------------------------------------
    def renderer(self, width: int, height: int) -> Any:
        key = (width, height)
        if key not in self._renderers:
            try:
                self._renderers[key] = mujoco.Renderer(self.model, height, width)
            except Exception as err:  # no GL context: EGL/OSMesa missing, or chosen too late
                from mujoco.rendering.classic import gl_context

                chosen = getattr(gl_context, "_MUJOCO_GL", "?") or "glfw (default)"
                raise ModelNotFound(
                    f"MuJoCo cannot render offscreen with back end {chosen!r}: {err}. Install libegl1 + "
                    "libgl1-mesa-dri (or libosmesa6 and MUJOCO_GL=osmesa); if mujoco was imported before "
                    "manualbot.sim, set MUJOCO_GL=egl in the environment"
                ) from err
        return self._renderers[key]

    def render(self, camera: str | None = None, depth: bool = True, width: int | None = None, height: int | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """Render ``(rgb uint8 HxWx3, depth float32 HxW metres or None)`` from ``camera``
        (default the Kinect-like sensor camera at its native 640x480)."""
        cam = camera or self.world.camera.name
        if mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, cam) < 0:
            raise InvalidInput(f"no camera named {cam!r}")
        w = width or self.world.camera.width
        h = height or self.world.camera.height
        r = self.renderer(w, h)
        r.disable_depth_rendering()
        r.update_scene(self.data, cam)
        rgb = r.render().copy()
        dep = None
        if depth:
            r.enable_depth_rendering()
            r.update_scene(self.data, cam)
            dep = r.render().astype(np.float32, copy=True)
            r.disable_depth_rendering()
        return rgb, dep

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["SimWorld", "ApplianceState", "KeyState", "CUP_CAPACITY"]
