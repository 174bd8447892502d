"""The synthetic demonstrator: a gloved person performing a task folder's demonstration (world side).

A gloved hand (MuJoCo mocap bodies: palm, thumb, index finger and the thesis's three marker
spheres — red thumb T, blue index I, yellow B between them) performs the task folder's
``demonstration`` steps (``pick`` an object, ``place`` it at a part, ``press`` a key, ``open`` /
``close`` a hinged part) in the world of :func:`manualbot.sim.scene.build_world`. Like a person in
the room it may read where things are (the simulator); the learner sees only the rendered RGB-D
recording. A held object rides with the hand, a pressed key and a turned part follow it. Frames
are rendered offscreen (``MUJOCO_GL=egl``) at 640x480 and 30 Hz, then given Kinect-like noise
(:class:`NoiseModel`).

Ground truth (robot frame): marker centres per frame, segment boundaries with labels (reach,
grasp, withdraw, transport, release, press) and the sub-actions (pick, place, press).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import manualbot.sim  # noqa: F401  (picks the headless GL back end before mujoco loads)
from manualbot.errors import InvalidInput, InvalidParameter, ModelNotFound
from manualbot.sim.human_motion import HumanMotion, HumanStyle
from manualbot.sim.scene import World, build_world
from manualbot.sim.sensor import NoiseModel, _NoisePool
from manualbot.task_folder import ObjectSpec, PartSpec, TaskSpec, load_task
from manualbot.tracking.hand import axis_angle_to_matrix, matrix_to_quaternion
from manualbot.tracking.recording import Demonstration, GroundTruth, Intrinsics

import mujoco

FPS = 30.0
MARKER_RADIUS = 0.012  # glove marker spheres [m]
B_TO_M = 0.065  # back-of-hand marker -> midpoint of the finger-tip markers [m]
MARKER_COLORS = {"T": (0.85, 0.1, 0.1), "I": (0.1, 0.2, 0.85), "B": (0.95, 0.85, 0.1)}  # the scene's look-alikes
GLOVE_RGBA = (0.22, 0.22, 0.25, 1.0)

#: A hinged part's site pose as a function of its opening angle (rad): (position m, rotation).
HingePose = Callable[[float], tuple[np.ndarray, np.ndarray]]


# ------------------------------------------------------------------------------ hand script
@dataclass
class _State:
    B: np.ndarray  # back-of-hand marker [m]
    R: np.ndarray  # hand frame (columns x, y, z)
    L: float  # finger distance [m]
    joints: dict[str, float] = field(default_factory=dict)  # part -> joint position the hand drives


@dataclass
class _Script:
    """Frames of a scripted demonstration: hand state per frame plus the labelled phases."""

    dt: float
    B: list[np.ndarray] = field(default_factory=list)
    R: list[np.ndarray] = field(default_factory=list)
    L: list[float] = field(default_factory=list)
    joints: list[dict[str, float]] = field(default_factory=list)
    attached: list[str | None] = field(default_factory=list)  # the object riding with the hand
    phases: list[dict[str, Any]] = field(default_factory=list)
    state: _State | None = None
    holding: str | None = None
    human: HumanMotion | None = None  # a person's way of moving (None: minimum jerk)

    @property
    def n(self) -> int:
        return len(self.B)

    def move(self, label: str, duration: float, target: _State, via: np.ndarray | None = None,
             sub_action: str | None = None, hinge_path: tuple[str, HingePose] | None = None) -> None:
        """Minimum-jerk move of every state component from the current state to ``target``.

        ``via`` bends the path of B through an intermediate point (a quadratic Bezier);
        ``hinge_path = (part, f)`` moves a hinged part with the hand: ``f(angle) -> (B, R)``.
        """
        assert self.state is not None
        k = self.human.frames(label, duration) if self.human else max(int(round(duration / self.dt)), 1)
        s0 = self.state
        start = self.n
        tau = np.arange(1, k + 1) / k
        s = self.human.profile(label, k) if self.human else 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        q0, q1 = matrix_to_quaternion(s0.R[None])[0], matrix_to_quaternion(target.R[None])[0]
        names = set(s0.joints) | set(target.joints)
        joints = {j: s0.joints.get(j, 0.0) + (target.joints.get(j, 0.0) - s0.joints.get(j, 0.0)) * s for j in names}
        if hinge_path is not None:
            part, f = hinge_path
            poses = [f(float(a)) for a in joints[part]]
            B = np.array([p[0] for p in poses])
            R = np.array([p[1] for p in poses])
        elif via is None:
            B = s0.B + (target.B - s0.B) * s[:, None]
            R = _quat_to_matrix(_slerp(q0, q1, s))
        else:
            B = ((1 - s) ** 2)[:, None] * s0.B + (2 * (1 - s) * s)[:, None] * via + (s**2)[:, None] * target.B
            R = _quat_to_matrix(_slerp(q0, q1, s))
        if self.human is not None:
            B, R = self.human.shape(label, s0.B, np.asarray(B), np.asarray(R), s, hinge_path is None, sub_action)
        self.B.extend(B)
        self.R.extend(R)
        self.L.extend(s0.L + (target.L - s0.L) * s)
        self.joints.extend({j: float(v[i]) for j, v in joints.items()} for i in range(k))
        self.attached.extend([self.holding] * k)
        self.state = _State(self.B[-1].copy(), self.R[-1].copy(), self.L[-1], dict(self.joints[-1]))
        if label != "idle":
            self.phases.append({"label": label, "start": start, "end": self.n - 1, "sub_action": sub_action})

    def hold(self, duration: float) -> None:
        assert self.state is not None
        self.move("idle", duration, self.state)

    def at(self, B: np.ndarray, R: np.ndarray, L: float) -> _State:
        """A target state that keeps the driven joints where they are."""
        assert self.state is not None
        return _State(B, R, L, dict(self.state.joints))


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (w, x, y, z) -> (..., 3, 3) rotation matrices."""
    w, x, y, z = np.moveaxis(np.asarray(q, float), -1, 0)
    rows = [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def _slerp(q0: np.ndarray, q1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Spherical interpolation from q0 to q1 at fractions ``s`` (K,) -> (K, 4)."""
    s = np.atleast_1d(np.asarray(s, float))[:, None]
    d = float(np.dot(q0, q1))
    if d < 0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0 + s * (q1 - q0)
        return q / np.linalg.norm(q, axis=1, keepdims=True)
    th = math.acos(d)
    return (np.sin((1 - s) * th) * q0 + np.sin(s * th) * q1) / math.sin(th)


def _hand_frame(forward: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """Hand frame with z along ``forward`` (towards the finger tips) and x (back of the hand)
    as close to ``up`` as possible; y = z x x points from thumb to index finger."""
    z = np.asarray(forward, float) / np.linalg.norm(forward)
    x = up - np.dot(up, z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _tilt(R: np.ndarray, roll: float, pitch: float) -> np.ndarray:
    """Rotate a hand frame about its own z (roll) and y (pitch) axes [rad]."""
    return R @ axis_angle_to_matrix(np.array([[0.0, 0, 1]]), np.array([roll]))[0] @ \
        axis_angle_to_matrix(np.array([[0.0, 1, 0]]), np.array([pitch]))[0]


def _state_at_M(M: np.ndarray, R: np.ndarray, L: float, **kw: float) -> _State:
    return _State(np.asarray(M, float) - B_TO_M * R[:, 2], R, L, **kw)


def _markers(B: np.ndarray, R: np.ndarray, L: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    M = B + B_TO_M * R[:, :, 2]
    half = 0.5 * L[:, None] * R[:, :, 1]
    return B, M + half, M - half


# ------------------------------------------------------------------------------ the actions
@dataclass
class _Scene:
    """What the demonstrator (a person in the room) knows: where things are right now."""

    world: World
    objects: dict[str, np.ndarray]  # object -> centre (m)
    sites: dict[str, np.ndarray]  # part -> site pose (4x4)
    hinge: dict[str, HingePose]  # hinged part -> f(angle) -> (site position, site rotation)
    picked_from: dict[str, np.ndarray] = field(default_factory=dict)  # object -> centre where it was last picked up (m)


_L_OPEN, _L_POINT = 0.125, 0.06


def _towards(p: np.ndarray, base: np.ndarray = np.zeros(3)) -> np.ndarray:
    """Horizontal unit direction from the person (at the robot's side of the table) to ``p``."""
    d = np.array([p[0] - base[0] + 0.3, p[1] - base[1], 0.0])
    return d / np.linalg.norm(d)


def _do_pick(sc: _Script, scene: _Scene, obj: ObjectSpec, rng: np.random.Generator) -> None:
    p = scene.objects[obj.name]
    fwd = _towards(p)
    R = _tilt(_hand_frame(fwd), rng.uniform(-0.1, 0.1), rng.uniform(-0.15, 0.05))
    L_obj = 2 * obj.radius + 0.024  # the finger-tip markers sit outside the object's wall
    grasp_h = obj.grasp.height if obj.grasp.height is not None else 0.6 * obj.height
    m_h = grasp_h + 0.053  # the finger-tip markers ride above the grasp point
    at = _state_at_M(np.array([p[0], p[1], m_h]), R, _L_OPEN + rng.uniform(-0.005, 0.005), **{})
    at.joints = dict(sc.state.joints) if sc.state else {}
    via = 0.5 * (sc.state.B + at.B) + np.array([0, 0, 0.06]) if sc.state is not None else None
    sc.move("reach", 1.3, at, via=via, sub_action="pick")
    sc.hold(0.3)
    sc.move("grasp", 0.5, sc.at(at.B, R, L_obj), sub_action="pick")
    sc.holding = obj.name
    sc.hold(0.3)
    sc.move("withdraw", 0.8, sc.at(at.B - 0.03 * fwd + np.array([0, 0, 0.10]) + rng.uniform(-0.005, 0.005, 3), R, L_obj),
            sub_action="pick")
    sc.hold(0.3)
    scene.picked_from[obj.name] = p.copy()
    scene.objects[obj.name] = None  # type: ignore[assignment]  (in hand)


def _do_place(sc: _Script, scene: _Scene, obj: ObjectSpec, at_part: str | None, rng: np.random.Generator) -> None:
    """Set the held object down at a part's place, or (``at_part`` None) back where it was picked up."""
    assert sc.state is not None
    if at_part is None:
        site, floor = scene.picked_from[obj.name], 0.0
    else:
        place = scene.world.task.parts[at_part].place
        site = scene.sites[at_part][:3, 3] + np.asarray(place.offset)
        floor = site[2] if place.surface else 0.0  # set on the part's surface, else on the table under it
    fwd = _towards(site)
    R = sc.state.R
    grasp_h = obj.grasp.height if obj.grasp.height is not None else 0.6 * obj.height
    m_h = floor + grasp_h + 0.053
    under = _state_at_M(np.array([site[0], site[1], m_h]), R, sc.state.L)
    under.joints = dict(sc.state.joints)
    sc.move("transport", 1.4, under, via=0.5 * (sc.state.B + under.B) + np.array([0, 0, 0.03]), sub_action="place")
    sc.hold(0.3)
    sc.move("release", 0.5, sc.at(under.B, R, _L_OPEN), sub_action="place")
    sc.holding = None
    sc.hold(0.3)
    sc.move("withdraw", 0.8, sc.at(under.B - 0.13 * fwd + np.array([0, -0.03, 0.06]) + rng.uniform(-0.005, 0.005, 3), R, _L_OPEN),
            sub_action="place")
    sc.hold(0.3)
    scene.objects[obj.name] = np.array([site[0], site[1], floor + obj.height / 2])


def _do_press(sc: _Script, scene: _Scene, part: PartSpec, rng: np.random.Generator) -> None:
    T = scene.sites[part.name]
    d = T[:3, :3] @ np.asarray(part.press.axis)  # into the key
    fwd = np.array([d[0], d[1], 0.0]) / max(np.linalg.norm(d[:2]), 1e-9)
    R = _tilt(_hand_frame(fwd), 0.0, -0.2)
    # the index finger tip marker sits above and behind the key face
    I_touch = T[:3, 3] - 0.014 * fwd + np.array([0.0, 0.0, 0.02])
    touch = _state_at_M(I_touch - 0.5 * _L_POINT * R[:, 1], R, _L_POINT)
    touch.joints = dict(sc.state.joints) if sc.state else {}
    sc.move("reach", 1.2, touch, sub_action="press")
    sc.hold(0.3)
    travel = 0.9 * scene.world.model.jnt_range[scene.world.joint_id(scene.world.part_joint(part.name)), 1]
    pushed = sc.at(touch.B + travel * fwd, R, _L_POINT)
    pushed.joints[part.name] = travel
    sc.move("press", 0.3, pushed, sub_action="press")
    sc.hold(max(0.2, min(part.press.hold, 1.0)))
    back = sc.at(touch.B, R, _L_POINT)
    back.joints[part.name] = 0.0
    sc.move("press", 0.3, back, sub_action="press")
    sc.hold(0.3)
    sc.move("withdraw", 0.9, sc.at(touch.B - 0.12 * fwd + np.array([0, -0.08, 0.03]) + rng.uniform(-0.005, 0.005, 3), R, 0.09),
            sub_action="press")
    sc.hold(0.4)


def _do_turn(sc: _Script, scene: _Scene, part: PartSpec, angle: float, rng: np.random.Generator) -> None:
    """Grasp a hinged part's handle and swing it to ``angle`` (rad from shut), then let go."""
    f = scene.hinge[part.name]
    a0 = sc.state.joints.get(part.name, 0.0) if sc.state else 0.0
    p0, R0 = f(a0)
    a = R0 @ np.array([1.0, 0.0, 0.0])  # the handle is approached along its site's +x
    fwd = np.array([a[0], a[1], 0.0]) / max(np.linalg.norm(a[:2]), 1e-9)
    R_h = _tilt(_hand_frame(fwd), rng.uniform(-0.1, 0.1), -0.1)
    L_open, L_bar = 0.10, 2 * (part.grasp.radius if part.grasp else 0.008) + 0.034
    at = _state_at_M(p0 + np.array([0.0, 0.0, 0.035]), R_h, L_open)
    at.joints = dict(sc.state.joints) if sc.state else {}
    via = 0.5 * (sc.state.B + at.B) + np.array([0, 0, 0.05]) if sc.state is not None else None
    sc.move("reach", 1.3, at, via=via, sub_action="pick")
    sc.hold(0.3)
    sc.move("grasp", 0.5, sc.at(at.B, R_h, L_bar), sub_action="pick")
    sc.hold(0.3)
    # the hand keeps its pose relative to the part while turning it
    B_rel, R_rel = R0.T @ (at.B - p0), R0.T @ R_h

    def hand(angle_: float) -> tuple[np.ndarray, np.ndarray]:
        p, R = f(angle_)
        return p + R @ B_rel, R @ R_rel

    B1, R1 = hand(angle)
    end = _State(B1, R1, L_bar, {**sc.state.joints, part.name: angle})  # type: ignore[union-attr]
    sc.move("transport", 1.6, end, hinge_path=(part.name, hand), sub_action="place")
    sc.hold(0.3)
    sc.move("release", 0.5, sc.at(B1, R1, L_open), sub_action="place")
    sc.hold(0.3)
    sc.move("withdraw", 0.9, sc.at(B1 - 0.1 * fwd + np.array([0.0, 0.0, 0.08]), R1, L_open), sub_action="place")
    sc.hold(0.5)


def _do_insert(sc: _Script, scene: _Scene, obj: ObjectSpec, at_part: str, rng: np.random.Generator) -> None:
    """Carry the held object above a slot, lower it straight in, let go, withdraw."""
    assert sc.state is not None
    part = scene.world.task.parts[at_part]
    site = scene.sites[at_part][:3, 3]
    R = sc.state.R
    fwd = R[:, 2] * np.array([1.0, 1.0, 0.0]) / max(np.linalg.norm(R[:2, 2]), 1e-9)
    grasp_h = obj.grasp.height if obj.grasp.height is not None else 0.6 * obj.height
    base = site[2] - part.insert.depth + 0.004
    above = _state_at_M(np.array([site[0], site[1], site[2] + 0.03 + grasp_h + 0.053]), R, sc.state.L)
    above.joints = dict(sc.state.joints)
    sc.move("transport", 1.4, above, via=0.5 * (sc.state.B + above.B) + np.array([0, 0, 0.05]), sub_action="place")
    sc.move("transport", 0.8, sc.at(above.B - np.array([0.0, 0.0, site[2] + 0.03 - base]), R, sc.state.L), sub_action="place")
    sc.hold(0.3)
    sc.move("release", 0.5, sc.at(sc.state.B, R, _L_OPEN), sub_action="place")
    sc.holding = None
    sc.hold(0.3)
    sc.move("withdraw", 0.8, sc.at(sc.state.B - 0.10 * fwd + np.array([0, 0, 0.06]) + rng.uniform(-0.005, 0.005, 3), R, _L_OPEN),
            sub_action="place")
    sc.hold(0.3)
    scene.objects[obj.name] = np.array([site[0], site[1], base + obj.height / 2])


def _do_pour(sc: _Script, scene: _Scene, obj: ObjectSpec, at_part: str, tilt: float, seconds: float, rng: np.random.Generator) -> None:
    """Carry the held vessel beside a container's opening, tip it about the hand's forward axis
    so its lip is over the opening, hold it, set it upright again."""
    assert sc.state is not None
    opening = scene.sites[at_part][:3, 3]
    R = sc.state.R
    z = R[:, 2]
    up = np.array([0.0, 0.0, 1.0])
    side = np.cross(z, up)
    side /= np.linalg.norm(side)
    grasp_h = obj.grasp.height if obj.grasp.height is not None else 0.6 * obj.height
    lip = (obj.height - grasp_h - 0.053) * up + obj.radius * side  # from the finger-tip midpoint, upright
    rot = axis_angle_to_matrix(z[None], np.array([tilt]))[0]
    M = opening + np.array([0.0, 0.0, 0.05]) - rot @ lip
    at = _state_at_M(M, R, sc.state.L)
    at.joints = dict(sc.state.joints)
    sc.move("transport", 1.6, at, via=0.5 * (sc.state.B + at.B) + np.array([0, 0, 0.08]), sub_action="place")
    sc.hold(0.2)
    sc.move("transport", 1.2, sc.at(at.B, rot @ R, sc.state.L), sub_action="place")
    sc.hold(seconds)
    sc.move("transport", 1.0, sc.at(at.B, R, sc.state.L), sub_action="place")
    sc.hold(0.3)


def _do_press_down(sc: _Script, scene: _Scene, part: PartSpec, hold: float, rng: np.random.Generator) -> None:
    """Push a part pressed from above (a lever) down with the index finger, hold, let it go."""
    T = scene.sites[part.name]
    fwd = _towards(T[:3, 3])
    R = _tilt(_hand_frame(fwd), 0.0, -0.5)
    I_touch = T[:3, 3] + np.array([0.0, 0.0, 0.012 + MARKER_RADIUS])
    touch = _state_at_M(I_touch - 0.5 * _L_POINT * R[:, 1], R, _L_POINT)
    touch.joints = dict(sc.state.joints) if sc.state else {}
    sc.move("reach", 1.2, touch, sub_action="press")
    sc.hold(0.3)
    travel = 0.9 * scene.world.model.jnt_range[scene.world.joint_id(scene.world.part_joint(part.name)), 1]
    pushed = sc.at(touch.B - np.array([0.0, 0.0, travel]), R, _L_POINT)
    pushed.joints[part.name] = travel
    sc.move("press", 0.4, pushed, sub_action="press")
    sc.hold(max(0.2, min(hold, 2.0)))
    back = sc.at(touch.B, R, _L_POINT)
    latched = any(latch.part == part.name for latch in scene.world.task.behaviour.latches)
    back.joints[part.name] = travel if latched else 0.0  # a latch keeps it down
    sc.move("press", 0.3, back, sub_action="press")
    sc.hold(0.3)
    sc.move("withdraw", 0.9, sc.at(touch.B - 0.10 * fwd + np.array([0, -0.06, 0.06]) + rng.uniform(-0.005, 0.005, 3), R, 0.09),
            sub_action="press")
    sc.hold(0.4)


def _pressed_down(part: PartSpec, site: np.ndarray) -> bool:
    d = site[:3, :3] @ np.asarray(part.press.axis)
    return bool(d[2] < -0.7)


def _script(world: World, data: mujoco.MjData, rng: np.random.Generator, dt: float, open_angle: float | None,
            human: HumanMotion | None = None) -> _Script:
    """The task folder's demonstration steps as one hand script."""
    spec = world.task
    scene = _Scene(world, {n: data.xpos[world.model.body(n).id].copy() for n in spec.objects},
                   {n: _site_pose(data, world.site_id(world.part_site(n))) for n in spec.parts},
                   {n: _hinge_fn(world, n) for n, p in spec.parts.items() if p.hinge is not None and p.joint is not None})
    sc = _Script(dt, human=human)
    first = spec.demonstration[0]
    p = scene.objects[first.target] if first.target in scene.objects else scene.sites[first.target][:3, 3]
    # the hand starts at rest beside what it will act on first: in front of an object, up and
    # to the side of a handle (the person stands beside the swing of a door)
    rest = np.array([p[0] - 0.16, p[1] + 0.30, p[2] + 0.10]) if first.do in ("open", "close", "lift", "lower") else np.array([p[0] - 0.30, p[1] + 0.06, 0.22])
    sc.state = _state_at_M(rest + rng.uniform(-0.01, 0.01, 3), _tilt(_hand_frame(np.array([1.0, 0.0, 0.0])), 0.2, -0.3), 0.08)
    sc.hold(0.5)
    for step in spec.demonstration:
        if step.do == "pick":
            _do_pick(sc, scene, spec.objects[step.target], rng)
        elif step.do == "place":
            _do_place(sc, scene, spec.objects[step.target], step.at, rng)
        elif step.do in ("press", "hold") and _pressed_down(spec.parts[step.target], scene.sites[step.target]):
            _do_press_down(sc, scene, spec.parts[step.target], spec.parts[step.target].press.hold, rng)
        elif step.do in ("press", "hold"):
            _do_press(sc, scene, spec.parts[step.target], rng)
        elif step.do == "insert":
            _do_insert(sc, scene, spec.objects[step.target], step.at or "", rng)
        elif step.do == "pour":
            _do_pour(sc, scene, spec.objects[step.target], step.at or "", step.angle, step.seconds, rng)
        else:  # open / close (lift / lower) a hinged part
            angle = (open_angle if open_angle is not None else step.angle) if step.do in ("open", "lift") else 0.0
            _do_turn(sc, scene, spec.parts[step.target], angle, rng)
    return _merge_press(sc)


def _site_pose(data: mujoco.MjData, sid: int) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = data.site_xmat[sid].reshape(3, 3)
    T[:3, 3] = data.site_xpos[sid]
    return T


def _hinge_fn(world: World, part: str) -> HingePose:
    """A hinged part's site pose as a function of its opening angle (rad)."""
    model = world.model
    scratch = mujoco.MjData(model)
    adr = int(model.jnt_qposadr[world.joint_id(world.part_joint(part))])
    site = world.site_id(world.part_site(part))

    def pose(q: float) -> tuple[np.ndarray, np.ndarray]:
        scratch.qpos[adr] = q
        mujoco.mj_kinematics(model, scratch)
        return scratch.site_xpos[site].copy(), scratch.site_xmat[site].reshape(3, 3).copy()

    return pose


def _merge_press(sc: _Script) -> _Script:
    """The press-in and release-back moves form one 'press' phase."""
    out: list[dict[str, Any]] = []
    for ph in sc.phases:
        if out and ph["label"] == "press" and out[-1]["label"] == "press":
            out[-1]["end"] = ph["end"]
        else:
            out.append(ph)
    sc.phases = out
    return sc


# ------------------------------------------------------------------------------ rendering
def _glove_mjcf() -> tuple[list[str], list[str]]:
    assets = [f'<material name="glove_{m}" rgba="{r} {g} {b} 1" specular="0" shininess="0" reflectance="0"/>'
              for m, (r, g, b) in MARKER_COLORS.items()]
    assets.append('<material name="glove_cloth" rgba="{} {} {} {}" specular="0.05"/>'.format(*GLOVE_RGBA))
    vis = 'contype="0" conaffinity="0" group="1"'
    bodies = [
        f'<body name="glove_palm" mocap="true"><geom {vis} type="box" size="0.011 0.04 0.045" material="glove_cloth"/></body>',
        f'<body name="glove_index" mocap="true"><geom {vis} type="capsule" size="0.009 0.03" material="glove_cloth"/></body>',
        f'<body name="glove_thumb" mocap="true"><geom {vis} type="capsule" size="0.01 0.025" material="glove_cloth"/></body>',
    ]
    for m in ("B", "I", "T"):
        bodies.append(f'<body name="glove_marker_{m}" mocap="true"><geom {vis} type="sphere" '
                      f'size="{MARKER_RADIUS}" material="glove_{m}"/></body>')
    return bodies, assets


def _capsule_pose(a: np.ndarray, b: np.ndarray, half: float, R_hand: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pose (centre, quaternion) of a capsule of half-length ``half`` ending at ``b``, pointing from a."""
    d = (b - a) / np.linalg.norm(b - a, axis=-1, keepdims=True)
    x = R_hand[:, :, 0] - np.sum(R_hand[:, :, 0] * d, axis=-1, keepdims=True) * d
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    R = np.stack([x, np.cross(d, x), d], axis=-1)
    return b - half * d, matrix_to_quaternion(R)


def _prepare(task: TaskSpec | str, seed: int, clutter: bool, placements: Mapping[str, tuple[float, float, float]] | None,
             fps: float, open_angle: float | None, style: HumanStyle | None = None) -> tuple[World, _Script, np.random.Generator]:
    """Build the scene with the glove and script the task (no rendering)."""
    spec = task if isinstance(task, TaskSpec) else load_task(task)
    if not spec.demonstration:
        raise InvalidInput(f"task {spec.name!r} declares no demonstration (task.json 'demonstration')")
    if not 1.0 <= fps <= 120.0:
        raise InvalidParameter(f"fps must be in [1, 120] Hz, got {fps}")
    rng = np.random.default_rng(seed)
    bodies, assets = _glove_mjcf()
    world = build_world(spec, placements, with_arm=False, clutter=clutter, seed=seed, extra_bodies=bodies, extra_assets=assets)
    data = mujoco.MjData(world.model)
    mujoco.mj_forward(world.model, data)
    human = None if style is None else HumanMotion(style, 1.0 / fps)
    script = _script(world, data, rng, 1.0 / fps, open_angle, human)
    if human is not None:  # one continuous tremor over the whole demonstration
        script.B, script.L = human.tremble(script.B, script.L)
    return world, script, rng


def _truth(script: _Script, n: int) -> GroundTruth:
    Bs, Rs, Ls = np.array(script.B[:n]), np.array(script.R[:n]), np.array(script.L[:n])
    B, I, T = _markers(Bs, Rs, Ls)
    segments = [dict(p) for p in script.phases if p["start"] < n]
    for p in segments:
        p["end"] = min(p["end"], n - 1)
    subs: list[dict[str, Any]] = []
    for p in segments:
        if subs and subs[-1]["label"] == p["sub_action"] and not _starts_new(subs[-1], p):
            subs[-1]["end"] = p["end"]
            subs[-1]["phases"].append(p["label"])
        else:
            subs.append({"label": p["sub_action"], "start": p["start"], "end": p["end"], "phases": [p["label"]]})
    return GroundTruth(B, I, T, segments, subs)


def demo_truth(task: TaskSpec | str, seed: int = 0, *, fps: float = FPS,
               placements: Mapping[str, tuple[float, float, float]] | None = None,
               open_angle: float | None = None, style: HumanStyle | None = None) -> tuple[np.ndarray, GroundTruth]:
    """Time stamps [s] and ground truth of :func:`render_demo` with the same arguments, without
    rendering a frame (cheap: for segmentation and DMP tests)."""
    _, script, _ = _prepare(task, seed, False, placements, fps, open_angle, style)
    return np.arange(script.n) / fps, _truth(script, script.n)


def render_demo(task: TaskSpec | str, seed: int = 0, clutter: bool = True, noise: bool = True,
                *, fps: float = FPS, noise_model: NoiseModel | None = None,
                placements: Mapping[str, tuple[float, float, float]] | None = None,
                max_frames: int | None = None, open_angle: float | None = None,
                progress: Callable[[int, int], None] | None = None, style: HumanStyle | None = None) -> Demonstration:
    """Render the task folder's demonstration (its ``demonstration`` steps) with ground truth.

    Args:
        task: a task folder, a shipped task's name, or a loaded :class:`TaskSpec`.
        seed: seeds the clutter placement, the hand's variations and the sensor noise.
        clutter: add the scene's look-alike objects (red, blue, yellow).
        noise: apply :class:`NoiseModel` (Kinect-like depth and colour noise).
        fps: frame rate [Hz].
        noise_model: override the default noise parameters.
        placements: name -> (x, y, yaw) of appliances and objects (default: nominal).
        max_frames: render only the first frames (for quick tests); ground truth is cut alike.
        open_angle: how far hinged parts are opened [rad] (default: each step's ``angle_deg``).
        progress: called as ``progress(done, total)`` after each rendered frame.
        style: a person's way of moving (:class:`~manualbot.sim.human_motion.HumanStyle`, e.g.
            ``HumanStyle.draw(seed)``); None: the scripted minimum-jerk motion.

    Returns:
        A :class:`Demonstration` in the robot frame (``T_robot_camera`` = the scene camera's pose)
        with ``truth`` (marker centres, segments, sub-actions) and ``meta`` (task, seed, noise).
    """
    world, script, rng = _prepare(task, seed, clutter, placements, fps, open_angle, style)
    model = world.model
    # sensor frames: no shadows, no multisampling (a Kinect image has neither; 3x faster)
    model.light_castshadow[:] = 0
    model.vis.quality.offsamples = 0
    data = mujoco.MjData(model)
    dt = 1.0 / fps
    n = script.n if max_frames is None else min(script.n, int(max_frames))
    if n < 1:
        raise InvalidParameter("max_frames must be >= 1")
    Bs = np.array(script.B[:n])
    Rs = np.array(script.R[:n])
    Ls = np.array(script.L[:n])
    B, I, T = _markers(Bs, Rs, Ls)
    qhand = matrix_to_quaternion(Rs)
    x_h, y_h, z_h = Rs[:, :, 0], Rs[:, :, 1], Rs[:, :, 2]
    palm_pos = B - 0.024 * x_h + 0.012 * z_h
    idx_pos, idx_q = _capsule_pose(B - 0.024 * x_h + 0.04 * z_h + 0.025 * y_h, I - 0.02 * x_h, 0.03, Rs)
    th_pos, th_q = _capsule_pose(B - 0.024 * x_h + 0.015 * z_h - 0.03 * y_h, T - 0.02 * x_h, 0.025, Rs)
    mocap = {name: model.body(name).mocapid[0] for name in
             ("glove_palm", "glove_index", "glove_thumb", "glove_marker_B", "glove_marker_I", "glove_marker_T")}
    spec = world.task
    obj_adr = {n: int(model.joint(f"{n}/free").qposadr[0]) for n in spec.objects}
    joint_adr = {n: int(model.jnt_qposadr[world.joint_id(world.part_joint(n))]) for n, p in spec.parts.items() if p.joint}
    cam = world.camera
    intr = Intrinsics(cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height)
    try:
        renderer = mujoco.Renderer(model, cam.height, cam.width)
    except Exception as err:  # no GL context
        import os

        raise ModelNotFound(f"MuJoCo cannot render offscreen (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {err}; "
                            "install libegl1 + libgl1-mesa-dri or libosmesa6") from err
    nm = noise_model or NoiseModel()
    pool = _NoisePool(cam.height, cam.width, rng) if noise else None
    rgb = np.empty((n, cam.height, cam.width, 3), np.uint8)
    depth = np.empty((n, cam.height, cam.width), np.uint16)
    T_obj_hand: np.ndarray | None = None
    obj_pose = {n: (data.qpos[a:a + 3].copy(), data.qpos[a + 3:a + 7].copy()) for n, a in obj_adr.items()}
    try:
        for k in range(n):
            held = script.attached[k]
            if held is not None:  # the object rides with the hand, never below the table
                Th = np.eye(4)
                Th[:3, :3], Th[:3, 3] = Rs[k], Bs[k]
                if T_obj_hand is None:
                    Tc = np.eye(4)
                    Tc[:3, :3], Tc[:3, 3] = _quat_to_matrix(obj_pose[held][1]), obj_pose[held][0]
                    T_obj_hand = np.linalg.inv(Th) @ Tc
                Tc = Th @ T_obj_hand
                pos = Tc[:3, 3].copy()
                pos[2] = max(pos[2], spec.objects[held].height / 2 + 0.0005)
                obj_pose[held] = (pos, matrix_to_quaternion(Tc[None, :3, :3])[0])
            else:
                T_obj_hand = None
            for name, adr in obj_adr.items():
                data.qpos[adr:adr + 3], data.qpos[adr + 3:adr + 7] = obj_pose[name]
            for part, value in script.joints[k].items():
                data.qpos[joint_adr[part]] = value
            for name, pos, quat in (("glove_palm", palm_pos[k], qhand[k]), ("glove_index", idx_pos[k], idx_q[k]),
                                    ("glove_thumb", th_pos[k], th_q[k]), ("glove_marker_B", B[k], qhand[k]),
                                    ("glove_marker_I", I[k], qhand[k]), ("glove_marker_T", T[k], qhand[k])):
                data.mocap_pos[mocap[name]] = pos
                data.mocap_quat[mocap[name]] = quat
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            renderer.disable_depth_rendering()
            renderer.update_scene(data, cam.name)
            colour = renderer.render()
            renderer.enable_depth_rendering()
            renderer.update_scene(data, cam.name)
            z = renderer.render()
            if noise:
                rgb[k], depth[k] = nm.apply(colour, z, rng, pool)
            else:
                rgb[k] = colour
                depth[k] = np.clip(np.round(z * 1000.0), 0, 65535).astype(np.uint16)
            if progress is not None:
                progress(k + 1, n)
    finally:
        renderer.close()
    truth = _truth(script, n)
    meta = {"task": spec.name, "seed": seed, "clutter": clutter, "noise": noise, "fps": fps, "synthetic": True,
            "marker_radius": MARKER_RADIUS, "noise_model": nm.__dict__ if noise else None,
            "clutter_objects": list(world.clutter), "style": None if style is None else style.to_dict(),
            "placements": {k: list(v) for k, v in world.placements.items()}}
    return Demonstration(rgb, depth, np.arange(n) * dt, intr, cam.T_world_camera.copy(), truth, meta)


def _starts_new(sub: dict[str, Any], phase: dict[str, Any]) -> bool:
    """A reach/transport after the sub-action's withdraw opens the next sub-action."""
    return "withdraw" in sub["phases"] and phase["label"] in ("reach", "transport")
