"""A running simulation: physics stepping, the task's declared appliance behaviour, RGB-D rendering.

:class:`SimWorld` wraps a :class:`~manualbot.sim.scene.World` with its ``mujoco.MjData`` and runs
what the task folder's ``behaviour`` declares (:class:`manualbot.task_folder.Behaviour`) —
interpreted here, never code from the folder:

- **presses**: a key or button part counts as pressed while its joint is beyond
  ``KEY_PRESSED_FRACTION`` of its travel (the joint's range); each new press is counted and fires
  the part's ``on_press`` events (toggle or set a state).
- **latches**: an MJCF equality holds a part (a door) while its state is true; when the state
  turns false the equality is switched off and the part's joint is given ``pop_velocity``; a
  latch with ``catch_deg`` catches again (its state turns true) once the part is back that near
  shut (a sprung cover closed until it clicks).
- **flows**: liquid leaves a spout part at its rate while the flow's condition holds (states and
  held keys). The falling stream is the vertical line below the spout's site; the volume goes
  into the container object whose opening that line passes through (upright within 20 deg, rim
  below the spout), otherwise it is spilled. Volumes are kept in millilitres.
- **pouring**: a container object holding liquid (``container.initial_ml``) keeps, when tilted
  by ``theta``, what a tilted cylinder holds below its rim (``pi r^2 (h - r tan theta)`` while the
  surface stays above the floor, ``pi r h^2 / (4 tan theta)`` after); the rest runs out at most
  at ``POUR_MAX_ML_S`` from the rim's lowest point, straight down, into what is under it (a
  container object, or a container part's ``fill`` opening, if the lid it is ``through`` is open
  at least ``FILL_OPEN_ANGLE``), else it is spilled.
- **timers**: when a state has been true for ``after_s``, the timer's ``set`` states apply.

This is the world side: it may read everything. The robot side sees it only through
:class:`~manualbot.sim.backend.SimBackend` (camera frames, joints, gripper).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import manualbot.sim  # noqa: F401  (GL back-end selection)
from manualbot.errors import InvalidInput, ModelNotFound
from manualbot.sim.scene import CONTAINER_WALL, KEY_PRESSED_FRACTION, World
from manualbot.task_folder import Condition

import mujoco


@dataclass
class KeyState:
    """A key's state: currently down, and how many separate presses were seen."""

    pressed: bool = False
    presses: int = 0
    max_depth: float = 0.0  # deepest travel seen (m)


@dataclass
class ApplianceState:
    """The appliances' logical state (everything not in ``MjData``)."""

    states: dict[str, bool] = field(default_factory=dict)
    keys: dict[str, KeyState] = field(default_factory=dict)
    liquid_ml: dict[str, float] = field(default_factory=dict)  # per container object
    spilled_ml: float = 0.0
    flowing: bool = False
    flow_time: float = 0.0  # s liquid ran

    def to_dict(self) -> dict[str, Any]:
        return {
            "states": dict(self.states),
            "keys": {k: {"pressed": v.pressed, "presses": v.presses, "max_depth_m": v.max_depth} for k, v in self.keys.items()},
            "liquid_ml": dict(self.liquid_ml),
            "spilled_ml": self.spilled_ml,
            "flow_time_s": self.flow_time,
        }


POUR_MAX_ML_S = 120.0  # how fast liquid can leave a tilted vessel's rim (ml/s)
FILL_OPEN_ANGLE = math.radians(20.0)  # a fill's lid open at least this far lets liquid in


def tilted_capacity_ml(radius: float, height: float, tilt: float) -> float:
    """Volume (ml) a cylinder (inner ``radius``, ``height``, m) tilted by ``tilt`` rad holds below
    its rim's lowest point (see module doc)."""
    if tilt >= math.pi / 2:
        return 0.0
    t = math.tan(max(tilt, 0.0))
    area = math.pi * radius**2
    if t * 2 * radius <= height:
        v = area * (height - radius * t)
    else:
        v = area * height**2 / (4 * radius * t)
    return v * 1e6


@dataclass(frozen=True)
class _Key:
    qadr: int
    travel: float


class SimWorld:
    """A world being simulated (see module doc)."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.model = world.model
        self.data = mujoco.MjData(self.model)
        m, spec = self.model, world.task
        self._keys: dict[str, _Key] = {}
        for name, part in spec.parts.items():
            if part.pressable:
                jid = world.joint_id(world.part_joint(name))
                self._keys[name] = _Key(int(m.jnt_qposadr[jid]), float(m.jnt_range[jid, 1]))
        self._latches = []
        self._latch_qadr: dict[str, int] = {}
        self._latch_hinged: dict[str, bool] = {}
        self._latch_left: dict[str, bool] = {}
        for latch in spec.behaviour.latches:
            eq = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"{spec.parts[latch.part].appliance}/{latch.equality}"))
            jid = world.joint_id(world.part_joint(latch.part))
            self._latches.append((latch, eq, int(m.jnt_dofadr[jid])))
            self._latch_qadr[latch.part] = int(m.jnt_qposadr[jid])
            self._latch_hinged[latch.part] = int(m.jnt_type[jid]) == int(mujoco.mjtJoint.mjJNT_HINGE)
            self._latch_left[latch.part] = False  # a catch needs the part to have left the catch zone first
        self._flows = [(f, world.site_id(world.part_site(f.source))) for f in spec.behaviour.flows]
        self._containers = {n: o for n, o in spec.objects.items() if o.capacity_ml is not None}
        self._rims = {n: world.site_id(f"{n}/rim") for n in self._containers}
        self._liquid_geoms = {n: int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{n}/liquid")) for n in self._containers}
        self._liquid_pos0 = {n: m.geom_pos[g].copy() for n, g in self._liquid_geoms.items()}
        self._fills = {n: (p, world.site_id(world.part_site(n))) for n, p in spec.parts.items() if p.fill is not None}
        self._timer_since: list[float | None] = []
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
        """Back to the initial state: arm at home, gripper open, the declared initial states."""
        mujoco.mj_resetData(self.model, self.data)
        if self.world.has_arm:
            self.data.qpos[self.arm_qadr] = self.world.arm_home
            self.data.ctrl[self.arm_act] = self.world.arm_home
            self.data.qpos[self.grip_qadr] = self.model.actuator_ctrlrange[self.grip_act, 1]
            self.data.ctrl[self.grip_act] = self.model.actuator_ctrlrange[self.grip_act, 1]
        b = self.world.task.behaviour
        self.state = ApplianceState(states=dict(b.states), keys={k: KeyState() for k in self._keys},
                                    liquid_ml={**{n: o.initial_ml for n, o in self._containers.items()}, **dict.fromkeys(self._fills, 0.0)})
        self._timer_since = [None] * len(b.timers)
        for latch, eq, _ in self._latches:
            self.data.eq_active[eq] = 1 if self.state.states[latch.state] else 0
            self._latch_left[latch.part] = False
        mujoco.mj_forward(self.model, self.data)
        self._update_visuals()

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return float(self.data.time)

    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep)

    def site_pose(self, name: str) -> np.ndarray:
        """4x4 world pose of the site ``name`` (a compiled name)."""
        sid = self.world.site_id(name)
        T = np.eye(4)
        T[:3, :3] = self.data.site_xmat[sid].reshape(3, 3)
        T[:3, 3] = self.data.site_xpos[sid]
        return T

    def part_pose(self, part: str) -> np.ndarray:
        """4x4 world pose of a task part's site (the truth; world side only)."""
        return self.site_pose(self.world.part_site(part))

    def object_pose(self, name: str) -> np.ndarray:
        """4x4 world pose of a loose object's centre (the truth; world side only)."""
        if name not in self.world.task.objects:
            raise InvalidInput(f"unknown object {name!r}; the task has: {sorted(self.world.task.objects)}")
        return self.site_pose(name)

    def joint_position(self, part: str) -> float:
        """A part's joint position (rad or m)."""
        jid = self.world.joint_id(self.world.part_joint(part))
        return float(self.data.qpos[self.model.jnt_qposadr[jid]])

    # ---- stepping ---------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` steps, running the appliances' behaviour after each."""
        for _ in range(int(n)):
            mujoco.mj_step(self.model, self.data)
            self._behave()
        self._update_visuals()

    def run_out_timers(self, limit: float = 30.0) -> float:
        """Step until no declared timer is running (a program ends, a switch pops up), at most
        ``limit`` s; returns the simulated seconds it took. The verifier checks the state the
        appliance ends in, not one half-way through its program."""
        t0 = self.time
        while any(t is not None for t in self._timer_since) and self.time - t0 < limit:
            self.step(25)
        return self.time - t0

    def _holds(self, c: Condition) -> bool:
        st = self.state
        return all(st.states[k] == v for k, v in c.states.items()) and all(st.keys[h].pressed for h in c.held)

    def _behave(self) -> None:
        st, b = self.state, self.world.task.behaviour
        for name, key in self._keys.items():
            depth = float(self.data.qpos[key.qadr])
            ks = st.keys[name]
            ks.max_depth = max(ks.max_depth, depth)
            threshold = KEY_PRESSED_FRACTION * key.travel
            down = depth > threshold
            if down and not ks.pressed:
                ks.presses += 1
                for ev in b.on_press:
                    if ev.part == name:
                        if ev.toggle is not None:
                            st.states[ev.toggle] = not st.states[ev.toggle]
                        st.states.update(ev.set)
            ks.pressed = down or (ks.pressed and depth > 0.5 * threshold)  # hysteresis
        for latch, eq, dof in self._latches:
            if latch.catch_deg is not None and not st.states[latch.state]:
                q = float(self.data.qpos[self._latch_qadr[latch.part]])
                caught = abs(q) <= (math.radians(latch.catch_deg) if self._latch_hinged[latch.part] else latch.catch_deg / 1000.0)
                if caught and self._latch_left[latch.part]:
                    st.states[latch.state] = True
                self._latch_left[latch.part] = self._latch_left[latch.part] or not caught
            engaged = st.states[latch.state]
            if bool(self.data.eq_active[eq]) != engaged:
                self.data.eq_active[eq] = 1 if engaged else 0
                if not engaged:
                    self.data.qvel[dof] = latch.pop_velocity
        for i, timer in enumerate(b.timers):
            if not st.states[timer.state]:
                self._timer_since[i] = None
            elif self._timer_since[i] is None:
                self._timer_since[i] = self.time
            elif self.time - (self._timer_since[i] or 0.0) >= timer.after_s:
                st.states.update(timer.set)
                self._timer_since[i] = None
        self._pour()
        st.flowing = False
        for flow, site in self._flows:
            if not self._holds(flow.when):
                continue
            st.flowing = True
            st.flow_time += self.dt
            dv = flow.rate_ml_s * self.dt
            self._receive(self._container_under(self.data.site_xpos[site]), dv)

    def _receive(self, target: str | None, dv: float) -> None:
        """``dv`` ml fall into ``target`` (a container object or part; None: the table)."""
        st = self.state
        if target is None:
            st.spilled_ml += dv
            return
        if target in self._containers:
            cap = float(self._containers[target].capacity_ml or 0.0)
        else:
            fill = self._fills[target][0].fill
            assert fill is not None  # only parts with a fill are in _fills
            cap = fill.capacity_ml
        room = cap - st.liquid_ml[target]
        st.liquid_ml[target] = min(cap, st.liquid_ml[target] + dv)
        st.spilled_ml += max(0.0, dv - max(room, 0.0))

    def _pour(self) -> None:
        """Liquid running out of tilted container objects (see module doc)."""
        st = self.state
        for name, obj in self._containers.items():
            if st.liquid_ml[name] <= 0.0:
                continue
            sid = self._rims[name]
            R = self.data.site_xmat[sid].reshape(3, 3)
            n = R[:, 2]
            tilt = math.acos(max(-1.0, min(1.0, float(n[2]))))
            inner = obj.radius - CONTAINER_WALL
            excess = st.liquid_ml[name] - tilted_capacity_ml(inner, obj.height - CONTAINER_WALL, tilt)
            if excess <= 0.0:
                continue
            dv = min(excess, POUR_MAX_ML_S * self.dt)
            st.liquid_ml[name] -= dv
            down = np.array([0.0, 0.0, -1.0]) + n[2] * n  # -z without its component along the axis
            lip = self.data.site_xpos[sid] + obj.radius * down / max(float(np.linalg.norm(down)), 1e-9)
            self._receive(self._container_under(lip, exclude=name), dv)

    def _container_under(self, spout: np.ndarray, exclude: str = "") -> str | None:
        """The container object or part whose opening the vertical line below ``spout`` enters."""
        for name, (part, sid) in self._fills.items():
            site = self.data.site_xpos[sid]
            assert part.fill is not None
            if part.fill.through is not None and self.joint_position(part.fill.through) < FILL_OPEN_ANGLE:
                continue  # the lid is shut: the stream runs off it
            if site[2] < spout[2] - 0.002 and math.hypot(spout[0] - site[0], spout[1] - site[1]) < part.fill.radius:
                return name
        for name, obj in self._containers.items():
            if name == exclude:
                continue
            sid = self._rims[name]
            rim = self.data.site_xpos[sid]
            R = self.data.site_xmat[sid].reshape(3, 3)
            upright = R[2, 2] > math.cos(math.radians(20.0))
            below = rim[2] < spout[2] - 0.002
            horiz = math.hypot(spout[0] - rim[0], spout[1] - rim[1])
            if upright and below and horiz < obj.radius - CONTAINER_WALL - 0.004:
                return name
        return None

    def _update_visuals(self) -> None:
        m = self.model
        for name, g in self._liquid_geoms.items():
            obj = self._containers[name]
            area = math.pi * (obj.radius - CONTAINER_WALL) ** 2
            level = self.state.liquid_ml[name] * 1e-6 / area
            half = max(level / 2, 0.0005)
            m.geom_size[g, 1] = half
            m.geom_pos[g, 2] = self._liquid_pos0[name][2] + half - 0.0005 + CONTAINER_WALL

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


__all__ = ["SimWorld", "ApplianceState", "KeyState"]
