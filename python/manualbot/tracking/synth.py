"""Synthetic human demonstrations with ground truth, rendered in the simulation's kitchen scene.

A gloved hand (MuJoCo mocap bodies: palm, thumb, index finger and the thesis's three marker
spheres — red thumb T, blue index I, yellow B between them) performs a scripted task in the world
of :func:`manualbot.sim.scene.build_world` (table, thermos pot with spout and keys, cup, microwave
oven, look-alike clutter in the markers' colours, the Kinect-like camera). The cup rides with the
hand while grasped, the thermos key and the microwave door follow the hand. Frames are rendered
offscreen (``MUJOCO_GL=egl``) at 640x480 and 30 Hz, then given Kinect-like noise
(:class:`NoiseModel`).

Tasks (:data:`SYNTH_TASKS`):

* ``dispensing-water`` (the thesis's demonstration): pick up the cup, place it under the spout,
  press the Push key, pick up the cup again;
* ``open-microwave-door``: reach for the door handle, grasp it, pull the door open, let go.

Ground truth (robot frame): marker centres per frame, segment boundaries with labels
(reach, grasp, withdraw, transport, release, press) and the sub-actions (pick, place, press).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from manualbot.errors import InvalidInput, InvalidParameter, ModelNotFound
from manualbot.tracking.hand import axis_angle_to_matrix, matrix_to_quaternion
from manualbot.tracking.recording import Demonstration, GroundTruth, Intrinsics

SYNTH_TASKS: tuple[str, ...] = ("dispensing-water", "open-microwave-door")
FPS = 30.0
MARKER_RADIUS = 0.012  # glove marker spheres [m]
B_TO_M = 0.065  # back-of-hand marker -> midpoint of the finger-tip markers [m]
MARKER_COLORS = {"T": (0.85, 0.1, 0.1), "I": (0.1, 0.2, 0.85), "B": (0.95, 0.85, 0.1)}  # the scene's look-alikes
GLOVE_RGBA = (0.22, 0.22, 0.25, 1.0)


@dataclass(frozen=True)
class NoiseModel:
    """Kinect-like sensor noise.

    Depth: Gaussian with sigma = ``depth_sigma_coeff`` * z^2 [m] (Khoshelham & Elberink 2012),
    quantised to ``depth_quantum``, random dropouts, dropouts along depth discontinuities; colour:
    Gaussian pixel noise of ``rgb_sigma`` grey levels.
    """

    depth_sigma_coeff: float = 2.85e-3
    depth_quantum: float = 0.001
    dropout_rate: float = 0.01
    edge_jump: float = 0.03
    edge_dropout: float = 0.5
    rgb_sigma: float = 4.0

    def apply(self, rgb: np.ndarray, depth_m: np.ndarray, rng: np.random.Generator,
              pool: _NoisePool | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Noisy (uint8 RGB, uint16 depth [mm]) from a clean render (depth in metres, 0 = none).

        ``pool`` (pre-drawn standard-normal fields, shifted at random per frame) makes a frame's
        noise ~5x cheaper than fresh draws; without it fresh noise is drawn.
        """
        h, w = depth_m.shape
        z = depth_m.astype(np.float32)
        gz, gc = pool.draw(h, w, rng) if pool is not None else (
            rng.standard_normal(z.shape, dtype=np.float32), rng.standard_normal(rgb.shape, dtype=np.float32))
        noisy = z + gz * (np.float32(self.depth_sigma_coeff) * z * z)
        q = np.float32(self.depth_quantum)
        noisy = np.round(noisy / q) * q
        drop = rng.random(z.shape, dtype=np.float32) < self.dropout_rate
        if self.edge_dropout > 0:
            jump = np.zeros(z.shape, bool)
            dz_x = np.abs(np.diff(z, axis=1)) > self.edge_jump
            dz_y = np.abs(np.diff(z, axis=0)) > self.edge_jump
            jump[:, 1:] |= dz_x
            jump[:, :-1] |= dz_x
            jump[1:, :] |= dz_y
            jump[:-1, :] |= dz_y
            drop |= jump & (rng.random(z.shape, dtype=np.float32) < self.edge_dropout)
        noisy[drop | (z <= 0)] = 0.0
        depth_mm = np.clip(np.round(noisy * 1000.0), 0, 65535).astype(np.uint16)
        col = rgb.astype(np.float32) + gc * np.float32(self.rgb_sigma)
        return np.clip(np.round(col), 0, 255).astype(np.uint8), depth_mm


class _NoisePool:
    """Standard-normal fields drawn once; each frame takes a randomly shifted window."""

    PAD = 96

    def __init__(self, h: int, w: int, rng: np.random.Generator) -> None:
        self.depth = rng.standard_normal((h + self.PAD, w + self.PAD), dtype=np.float32)
        self.rgb = rng.standard_normal((h + self.PAD, w + self.PAD, 3), dtype=np.float32)

    def draw(self, h: int, w: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        a, b, c, d = rng.integers(0, self.PAD, 4)
        return self.depth[a:a + h, b:b + w], self.rgb[c:c + h, d:d + w]


# ------------------------------------------------------------------------------ hand script
@dataclass
class _State:
    B: np.ndarray  # back-of-hand marker [m]
    R: np.ndarray  # hand frame (columns x, y, z)
    L: float  # finger distance [m]
    key: float = 0.0  # push-key travel [m]
    door: float = 0.0  # microwave door angle [rad]


@dataclass
class _Script:
    """Frames of a scripted demonstration: hand state per frame plus the labelled phases."""

    dt: float
    B: list[np.ndarray] = field(default_factory=list)
    R: list[np.ndarray] = field(default_factory=list)
    L: list[float] = field(default_factory=list)
    key: list[float] = field(default_factory=list)
    door: list[float] = field(default_factory=list)
    attached: list[bool] = field(default_factory=list)
    follow_door: list[bool] = field(default_factory=list)
    phases: list[dict[str, Any]] = field(default_factory=list)
    state: _State | None = None
    holding: bool = False
    door_sign: float = 1.0  # hinge angle = door_sign * opening angle

    @property
    def n(self) -> int:
        return len(self.B)

    def move(self, label: str, duration: float, target: _State, via: np.ndarray | None = None,
             sub_action: str | None = None, door_path: Any = None) -> None:
        """Minimum-jerk move of every state component from the current state to ``target``.

        ``via`` bends the path of B through an intermediate point (a quadratic Bezier), ``door_path``
        maps the door angle to the hand state (the hand holds the handle).
        """
        assert self.state is not None
        k = max(int(round(duration / self.dt)), 1)
        s0 = self.state
        start = self.n
        tau = np.arange(1, k + 1) / k
        s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        q0, q1 = matrix_to_quaternion(s0.R[None])[0], matrix_to_quaternion(target.R[None])[0]
        door = s0.door + (target.door - s0.door) * s
        if door_path is not None:
            poses = [door_path(float(angle)) for angle in door]  # one MuJoCo kinematics call each
            B = np.array([p[0] for p in poses])
            R = np.array([p[1] for p in poses])
        else:
            if via is None:
                B = s0.B + (target.B - s0.B) * s[:, None]
            else:
                B = ((1 - s) ** 2)[:, None] * s0.B + (2 * (1 - s) * s)[:, None] * via + (s**2)[:, None] * target.B
            R = _quat_to_matrix(_slerp(q0, q1, s))
        self.B.extend(B)
        self.R.extend(R)
        self.L.extend(s0.L + (target.L - s0.L) * s)
        self.key.extend(s0.key + (target.key - s0.key) * s)
        self.door.extend(door)
        self.attached.extend([self.holding] * k)
        self.follow_door.extend([door_path is not None] * k)
        self.state = _State(self.B[-1].copy(), self.R[-1].copy(), self.L[-1], self.key[-1], self.door[-1])
        if label != "idle":
            self.phases.append({"label": label, "start": start, "end": self.n - 1, "sub_action": sub_action})

    def hold(self, duration: float) -> None:
        assert self.state is not None
        self.move("idle", duration, self.state)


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


# ------------------------------------------------------------------------------ the tasks
def _script_dispensing_water(sites: dict[str, np.ndarray], cup0: np.ndarray, rng: np.random.Generator,
                             dt: float) -> _Script:
    sc = _Script(dt)
    jitter = lambda s=0.01: rng.uniform(-s, s, 3)  # noqa: E731 - a human never repeats exactly
    fwd = np.array([1.0, 0.0, 0.0])
    R_grasp = _tilt(_hand_frame(fwd), rng.uniform(-0.1, 0.1), rng.uniform(-0.15, 0.05))
    L_open, L_cup, L_point = 0.125 + rng.uniform(-0.005, 0.005), 0.094, 0.06
    m_h = 0.108  # height of the finger-tip markers while holding the cup
    home = _state_at_M(np.array([cup0[0] - 0.30, cup0[1] + 0.06, 0.22]) + jitter(),
                       _tilt(_hand_frame(fwd), 0.2, -0.3), 0.08)
    sc.state = home
    sc.hold(0.5)
    spout = sites["spout"]
    key = sites["push_key"]
    # 1. pick up the cup
    at_cup = _state_at_M(np.array([cup0[0], cup0[1], m_h]), R_grasp, L_open)
    sc.move("reach", 1.3, at_cup, via=0.5 * (home.B + at_cup.B) + np.array([0, 0, 0.06]), sub_action="pick")
    sc.hold(0.3)
    sc.move("grasp", 0.5, _State(at_cup.B, R_grasp, L_cup), sub_action="pick")
    sc.holding = True
    sc.hold(0.3)
    lifted = _State(at_cup.B + np.array([-0.02, 0.03, 0.10]) + jitter(0.005), R_grasp, L_cup)
    sc.move("withdraw", 0.8, lifted, sub_action="pick")
    sc.hold(0.3)
    # 2. place it just beneath the spout
    under = _state_at_M(np.array([spout[0], spout[1], m_h]), R_grasp, L_cup)
    sc.move("transport", 1.4, under, via=0.5 * (lifted.B + under.B) + np.array([0, 0, 0.03]), sub_action="place")
    sc.hold(0.3)
    sc.holding = True
    sc.move("release", 0.5, _State(under.B, R_grasp, L_open), sub_action="place")
    sc.holding = False
    sc.hold(0.3)
    back = _State(under.B + np.array([-0.13, -0.03, 0.06]) + jitter(0.005), R_grasp, L_open)
    sc.move("withdraw", 0.8, back, sub_action="place")
    sc.hold(0.3)
    # 3. press the Push key: the index finger tip marker sits above and behind the key face
    R_press = _tilt(_hand_frame(fwd), 0.0, -0.2)
    I_touch = key + np.array([-0.014, 0.0, 0.02])
    M_touch = I_touch - 0.5 * L_point * R_press[:, 1]
    touch = _state_at_M(M_touch, R_press, L_point)
    sc.move("reach", 1.2, touch, sub_action="press")
    sc.hold(0.3)
    pushed = _State(touch.B + 0.009 * fwd, R_press, L_point, key=0.009)
    sc.move("press", 0.3, pushed, sub_action="press")
    sc.hold(0.2)
    sc.move("press", 0.3, touch, sub_action="press")
    sc.hold(0.3)
    away = _State(touch.B + np.array([-0.12, -0.08, 0.03]) + jitter(0.005), R_press, 0.09)
    sc.move("withdraw", 0.9, away, sub_action="press")
    sc.hold(0.4)
    # 4. pick up the cup again
    sc.move("reach", 1.2, under.__class__(under.B, R_grasp, L_open), sub_action="pick")
    sc.hold(0.3)
    sc.move("grasp", 0.5, _State(under.B, R_grasp, L_cup), sub_action="pick")
    sc.holding = True
    sc.hold(0.3)
    sc.move("withdraw", 1.0, _State(under.B + np.array([-0.12, -0.05, 0.09]), R_grasp, L_cup), sub_action="pick")
    sc.hold(0.5)
    return _merge_press(sc)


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


def _script_open_microwave_door(sites: dict[str, np.ndarray], door_pose: Any, rng: np.random.Generator,
                                dt: float, max_angle: float) -> _Script:
    """``door_pose(angle) -> (position, rotation)`` of the door body for a hinge angle [rad]."""
    sc = _Script(dt)
    fwd = np.array([1.0, 0.0, 0.0])
    handle0 = sites["door_handle"]
    home = _state_at_M(handle0 + np.array([-0.16, 0.30, 0.10]) + rng.uniform(-0.01, 0.01, 3),
                       _tilt(_hand_frame(fwd), 0.2, -0.3), 0.08)
    sc.state = home
    sc.hold(0.5)
    R_h = _tilt(_hand_frame(fwd), rng.uniform(-0.1, 0.1), -0.1)
    L_open, L_bar = 0.10, 0.05
    M_h = handle0 + np.array([0.0, 0.0, 0.035])
    at = _state_at_M(M_h, R_h, L_open)
    sc.move("reach", 1.3, at, via=0.5 * (home.B + at.B) + np.array([0, 0, 0.05]), sub_action="pick")
    sc.hold(0.3)
    sc.move("grasp", 0.5, _State(at.B, R_h, L_bar), sub_action="pick")
    sc.holding = False  # the door is moved by the hand, the cup stays
    sc.hold(0.3)
    # the hand keeps its pose relative to the door while pulling it open
    sc.door_sign = float(getattr(door_pose, "sign", 1.0))
    p0, R0 = door_pose(0.0)
    B_rel, R_rel = R0.T @ (at.B - p0), R0.T @ R_h

    def door_path(angle: float) -> tuple[np.ndarray, np.ndarray]:
        p, R = door_pose(angle)
        return p + R @ B_rel, R @ R_rel

    B1, R1 = door_path(max_angle)
    sc.move("transport", 1.6, _State(B1, R1, L_bar, door=max_angle), door_path=door_path, sub_action="place")
    sc.hold(0.3)
    sc.move("release", 0.5, _State(B1, R1, L_open, door=max_angle), sub_action="place")
    sc.hold(0.3)
    sc.move("withdraw", 0.9, _State(B1 + np.array([0.02, 0.15, 0.08]), R1, L_open, door=max_angle), sub_action="place")
    sc.hold(0.5)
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


def _prepare(task: str, seed: int, clutter: bool, cup_pose: tuple[float, float, float] | None, fps: float,
             door_angle: float) -> tuple[Any, _Script, np.random.Generator, np.ndarray]:
    """Build the scene with the glove and script the task (no rendering)."""
    if task not in SYNTH_TASKS:
        raise InvalidInput(f"unknown synthetic task {task!r}; known: {', '.join(SYNTH_TASKS)}")
    if not 1.0 <= fps <= 120.0:
        raise InvalidParameter(f"fps must be in [1, 120] Hz, got {fps}")
    try:
        import manualbot.sim  # noqa: F401  (picks the headless GL back end before mujoco loads)
        from manualbot.sim.scene import build_world

        import mujoco
    except ImportError as err:  # pragma: no cover - mujoco is a dependency
        raise ModelNotFound(f"rendering needs mujoco and manualbot.sim ({err})") from err
    rng = np.random.default_rng(seed)
    bodies, assets = _glove_mjcf()
    world = build_world(task, cup_pose=cup_pose, with_arm=False, clutter=clutter, seed=seed,
                        extra_bodies=bodies, extra_assets=assets)
    data = mujoco.MjData(world.model)
    mujoco.mj_forward(world.model, data)
    sites = {role: data.site_xpos[world.site_id(role)].copy() for role in world.sites}
    cup0 = data.xpos[world.model.body("cup").id].copy()
    dt = 1.0 / fps
    if task == "dispensing-water":
        script = _script_dispensing_water(sites, cup0, rng, dt)
    else:
        script = _script_open_microwave_door(sites, _door_pose_fn(world, sites), rng, dt, door_angle)
    return world, script, rng, cup0


def _door_pose_fn(world: Any, sites: dict[str, np.ndarray]) -> Any:
    """Door body pose as a function of the opening angle; the sign is chosen so that the door
    swings out towards the person (the handle moves away from the oven's front)."""
    import mujoco

    model = world.model
    scratch = mujoco.MjData(model)
    adr = int(model.joint(world.appliance_joints["door"]).qposadr[0])
    body = model.body("microwave_door").id
    site = world.site_id("door_handle")

    def pose(q: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        scratch.qpos[adr] = q
        mujoco.mj_kinematics(model, scratch)
        return scratch.xpos[body].copy(), scratch.xmat[body].reshape(3, 3).copy(), scratch.site_xpos[site].copy()

    front = np.array([-1.0, 0.0, 0.0])  # the person stands at -x
    sign = 1.0 if np.dot(pose(0.3)[2] - sites["door_handle"], front) > 0 else -1.0

    def door_pose(angle: float) -> tuple[np.ndarray, np.ndarray]:
        p, R, _ = pose(sign * angle)
        return p, R

    door_pose.sign = sign  # type: ignore[attr-defined]
    return door_pose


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


def demo_truth(task: str = "dispensing-water", seed: int = 0, *, fps: float = FPS,
               cup_pose: tuple[float, float, float] | None = None,
               door_angle: float = math.radians(30)) -> tuple[np.ndarray, GroundTruth]:
    """Time stamps [s] and ground truth of :func:`render_demo` with the same arguments, without
    rendering a frame (cheap: for segmentation and DMP tests)."""
    _, script, _, _ = _prepare(task, seed, False, cup_pose, fps, door_angle)
    return np.arange(script.n) / fps, _truth(script, script.n)


def render_demo(task: str = "dispensing-water", seed: int = 0, clutter: bool = True, noise: bool = True,
                *, fps: float = FPS, noise_model: NoiseModel | None = None, cup_pose: tuple[float, float, float] | None = None,
                max_frames: int | None = None, door_angle: float = math.radians(30),
                progress: Callable[[int, int], None] | None = None) -> Demonstration:
    """Render a synthetic demonstration with ground truth.

    Args:
        task: one of :data:`SYNTH_TASKS`.
        seed: seeds the clutter placement, the hand's variations and the sensor noise.
        clutter: add the scene's look-alike objects (red, blue, yellow).
        noise: apply :class:`NoiseModel` (Kinect-like depth and colour noise).
        fps: frame rate [Hz].
        noise_model: override the default noise parameters.
        cup_pose: (x, y, yaw) of the cup (default: the scene's nominal pose).
        max_frames: render only the first frames (for quick tests); ground truth is cut alike.
        door_angle: how far the microwave door is pulled open [rad].
        progress: called as ``progress(done, total)`` after each rendered frame.

    Returns:
        A :class:`Demonstration` in the robot frame (``T_robot_camera`` = the scene camera's pose)
        with ``truth`` (marker centres, segments, sub-actions) and ``meta`` (task, seed, noise).
    """
    if task not in SYNTH_TASKS:
        raise InvalidInput(f"unknown synthetic task {task!r}; known: {', '.join(SYNTH_TASKS)}")
    if not 1.0 <= fps <= 120.0:
        raise InvalidParameter(f"fps must be in [1, 120] Hz, got {fps}")
    world, script, rng, cup0 = _prepare(task, seed, clutter, cup_pose, fps, door_angle)
    import mujoco

    from manualbot.sim.scene import CUP_HEIGHT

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
    jnt = {role: model.joint(world.appliance_joints[role]) for role in ("push_key", "door", "cup")}
    cup_adr = int(jnt["cup"].qposadr[0])
    key_adr = int(jnt["push_key"].qposadr[0])
    door_adr = int(jnt["door"].qposadr[0])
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
    T_cup_hand = None
    cup_pos, cup_quat = cup0.copy(), data.qpos[cup_adr + 3:cup_adr + 7].copy()
    try:
        for k in range(n):
            if script.attached[k]:
                Th = np.eye(4)
                Th[:3, :3], Th[:3, 3] = Rs[k], Bs[k]
                if T_cup_hand is None:
                    Tc = np.eye(4)
                    Tc[:3, :3], Tc[:3, 3] = _quat_to_matrix(cup_quat), cup_pos
                    T_cup_hand = np.linalg.inv(Th) @ Tc
                Tc = Th @ T_cup_hand
                cup_pos = Tc[:3, 3].copy()
                cup_pos[2] = max(cup_pos[2], CUP_HEIGHT / 2 + 0.0005)
                cup_quat = matrix_to_quaternion(Tc[None, :3, :3])[0]
            else:
                T_cup_hand = None
            data.qpos[cup_adr:cup_adr + 3] = cup_pos
            data.qpos[cup_adr + 3:cup_adr + 7] = cup_quat
            data.qpos[key_adr] = script.key[k]
            data.qpos[door_adr] = script.door_sign * script.door[k]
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
    meta = {"task": task, "seed": seed, "clutter": clutter, "noise": noise, "fps": fps, "synthetic": True,
            "marker_radius": MARKER_RADIUS, "noise_model": nm.__dict__ if noise else None,
            "clutter_objects": list(world.clutter)}
    return Demonstration(rgb, depth, np.arange(n) * dt, intr, cam.T_world_camera.copy(), truth, meta)


def _starts_new(sub: dict[str, Any], phase: dict[str, Any]) -> bool:
    """A reach/transport after the sub-action's withdraw opens the next sub-action."""
    return "withdraw" in sub["phases"] and phase["label"] in ("reach", "transport")
