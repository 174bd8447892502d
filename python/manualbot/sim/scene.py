"""MuJoCo world builder: the thesis's kitchen table, appliances, cup, clutter, Kinect and LWA3 arm.

``build_world(...)`` generates an MJCF document and compiles it into a :class:`World`: the
``mujoco.MjModel`` plus every name and transform another stage needs (camera intrinsics,
``T_world_camera``, ``T_world_base``, the role -> site-name map, actuator and joint names). The
running physics (spring keys, the lock latch, water flow, the microwave latch, rendering) lives in
:mod:`manualbot.sim.runtime`.

Frames and units (metres, radians, kilograms):

- **world** = the table frame: origin on the table-top plane (z = 0) straight above the arm's
  base, z up, x forward (towards the appliances), y to the left. The arm stands on a pedestal
  beside the table with its base flange 0.20 m below the table top (shoulder 0.10 m above it,
  so a horizontal side grasp reaches the whole cup region): ``World.T_world_base`` is a
  translation by (0, 0, -0.20) unless ``base_pose`` says otherwise. IK works in the base frame.
- **camera** (``T_world_camera``) uses the OpenCV/Kinect *optical* convention: x right, y down,
  z along the viewing direction, so ``[u, v, 1] ~ K @ p_camera`` with pixel centres at integer
  coordinates (``cx = W/2 - 0.5``). Depth images from :meth:`SimWorld.render` are planar z-depth
  in metres (the Kinect convention), not ray length.

Scene layout (world frame) for ``dispensing-water`` and ``cooking-food``; ``open-microwave-door``
moves the appliances (see :func:`layout`: the oven straight in front of the robot, its door
hinged at the right edge with the control panel right of the hinge, the pot and cup aside, the
camera aimed at the oven):

- thermos pot: a cylinder at (0.81, 0.36) with a spout on its front face (towards the robot),
  outlet site ``"spout"`` 0.15 m above the table; a control panel above the spout carries the
  spring-loaded **Lock/Unlock** key (site ``"lock_key"``) and **Push** key (``"push_key"``),
  both pressed along +x.
- cup: a free body (site ``"cup"`` at its centre, ``"cup_rim"`` at the centre of its opening),
  0.09 m tall, outer radius 0.035 m, nominal pose (0.74, -0.02, yaw 0); parametric via
  ``cup_pose=(x, y, yaw)``. ``sample_cup_pose`` draws the issue's "displaced up to +-10 cm and
  rotated at random" poses.
- microwave oven at (0.82, -0.56): a box with a door hinged on a vertical axis at its right
  (-y) front edge (site ``"door_hinge"``), latched shut until the spring-loaded door-release
  button (``"microwave_button"``) is pressed, and a vertical handle bar (site ``"door_handle"``,
  frame = the door's, x into the oven).
- clutter (``clutter=True``): look-alike objects in the glove markers' colours (red, blue, yellow)
  and a second cup, placed at random from ``seed`` outside the cup's sampling region.
- camera ``"kinect"``: 640x480, fx = fy = 525 px (Kinect v1), 1.25 m above the table looking
  down at the workspace.
- arm (``with_arm=True``): the LWA3 chain generated from ``manualbot.kinematics.Arm.lwa3().joints``
  (so simulation and IK share one model) with a parallel two-finger gripper on the flange;
  position servos on every joint with gravity compensation; elliptic friction cones and
  ``impratio = 10`` so grasps hold.

Extending the scene (issue 7 renders the human demonstration here): pass MJCF ``<body>``
fragments as ``extra_bodies`` (inserted into ``<worldbody>``; typically ``mocap="true"`` bodies
for a gloved hand) and ``<material>``/``<texture>``/``<mesh>`` fragments as ``extra_assets``.
Use ``with_arm=False`` when the robot should not appear.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

import manualbot.sim  # noqa: F401  (selects the headless GL back end before mujoco loads)
from manualbot.errors import InvalidInput, InvalidParameter

import mujoco

TASKS: tuple[str, ...] = ("dispensing-water", "open-microwave-door", "cooking-food")

# ---- geometry constants (metres) -----------------------------------------------------------
TABLE_HALF = (0.58, 0.95, 0.02)  # half extents of the table top slab
TABLE_CENTRE = (0.68, 0.0)
POT_POS = (0.81, 0.36)
POT_RADIUS = 0.08
POT_HEIGHT = 0.30
SPOUT_HEIGHT = 0.15  # outlet height above the table
SPOUT_LENGTH = 0.07  # how far the outlet sits in front of the pot wall
PANEL_HEIGHT = 0.235  # centre height of the key panel
KEY_TRAVEL = 0.010  # spring keys travel (m)
KEY_PRESSED_FRACTION = 0.6  # a key counts as pressed beyond this fraction of its travel
CUP_RADIUS = 0.035
CUP_HEIGHT = 0.09
CUP_WALL = 0.004
CUP_MASS = 0.12
CUP_NOMINAL = (0.74, -0.02, 0.0)
CUP_MAX_OFFSET = 0.10
MICRO_POS = (0.82, -0.56)
MICRO_HALF = (0.17, 0.22, 0.14)
DOOR_THICK = 0.02
HANDLE_RADIUS = 0.008  # microwave door handle bar (m)
CAMERA_WIDTH = 640
CAMERA_HEIGHT = 480
CAMERA_F = 525.0  # Kinect v1 focal length (px)
CAMERA_POS = (0.45, -0.05, 1.25)
CAMERA_TARGET = (0.80, -0.05, 0.0)

# Gripper (Taiyo ESG1-like parallel fingers) in the flange frame: z = approach direction.
PALM_LENGTH = 0.05
FINGER_LENGTH = 0.07
FINGER_HALF = (0.012, 0.006, FINGER_LENGTH / 2)  # (x width, y thickness, z length)
FINGER_STROKE = 0.055  # each finger: 0 = closed on the centre line, 0.055 = open
TCP_OFFSET = PALM_LENGTH + 0.045  # flange -> grasp centre along z (palm face 4.5 cm behind)
FINGERTIP_OFFSET = PALM_LENGTH + FINGER_LENGTH  # flange -> finger tips along z

# Link visuals/collision radii and masses of the LWA3 (metres, kg; lwa3.urdf).
ARM_RADII = (0.06, 0.06, 0.055, 0.05, 0.045, 0.04, 0.035)
ARM_MASSES = (5.9907, 5.734939, 4.214668, 3.669819, 2.313272, 2.057856, 1.120198)
ARM_KP = (1500.0, 1500.0, 800.0, 800.0, 300.0, 200.0, 100.0)  # N m / rad
ARM_HOME = (0.0, -0.171, 0.0, -1.668, 0.0, 0.269, 0.0)  # rad: TCP at (0.60, 0, 0.35) m, approach +x

# Collision classes: environment (1/1) collides with everything; arm links (2/1) collide with
# the environment but not with each other.
_ENV = {"contype": "1", "conaffinity": "1"}
_ARM = {"contype": "2", "conaffinity": "1"}
_VISUAL = {"contype": "0", "conaffinity": "0", "group": "1"}

#: Role -> site name, stable across versions (other stages and issue 7 rely on these).
SITES: dict[str, str] = {
    "spout": "spout",
    "lock_key": "lock_key",
    "push_key": "push_key",
    "cup": "cup",
    "cup_rim": "cup_rim",
    "pot": "pot",
    "microwave_button": "microwave_button",
    "door_handle": "door_handle",
    "door_hinge": "door_hinge_site",
    "tcp": "tcp",
    "fingertip": "fingertip",
    "flange": "flange",
}

#: Role -> joint name of the appliances' moving parts.
APPLIANCE_JOINTS: dict[str, str] = {
    "lock_key": "lock_key_slide",
    "push_key": "push_key_slide",
    "microwave_button": "microwave_button_slide",
    "door": "door_hinge",
    "cup": "cup_free",
}


class ArmJoint(Protocol):
    """What the builder needs of one joint of ``Arm.joints`` (duck-typed)."""

    origin: Any  # 4x4: parent joint frame -> this joint frame at q = 0
    axis: Any  # (3,) unit rotation axis in this joint's frame


@dataclass(frozen=True)
class ArmChain:
    """A serial revolute chain in the form the scene builder consumes.

    ``origins[i]`` is the 4x4 transform from joint i-1's frame (the base for i = 0) to joint i's
    frame at q = 0; ``axes[i]`` is joint i's unit axis in its own frame; ``lower``/``upper`` are
    limits (rad); ``T_last_flange`` is the fixed transform from the last joint frame to the tool
    flange.
    """

    names: tuple[str, ...]
    origins: np.ndarray  # (n, 4, 4)
    axes: np.ndarray  # (n, 3)
    lower: np.ndarray  # (n,)
    upper: np.ndarray  # (n,)
    T_last_flange: np.ndarray  # (4, 4)

    @property
    def n(self) -> int:
        return len(self.names)

    @classmethod
    def from_arm(cls, arm: Any) -> ArmChain:
        """Build from a ``manualbot.kinematics.Arm`` (uses its ``joints`` and tool frame)."""
        return chain_from_arm(arm)


def chain_from_arm(arm: Any) -> ArmChain:
    """Convert ``manualbot.kinematics.Arm`` (``.joints`` chain) into an :class:`ArmChain`.

    Accepts either a ``joints`` object with array attributes (``origins``/``axes``/``lower``/
    ``upper`` or ``limits``) or a sequence of per-joint records with ``origin``/``axis``/limits.
    """
    joints = arm.joints
    if hasattr(joints, "origins"):
        origins = np.asarray(joints.origins, dtype=float)
        axes = np.asarray(joints.axes, dtype=float)
        if hasattr(joints, "limits"):
            lim = np.asarray(joints.limits, dtype=float)
            lower, upper = lim[:, 0], lim[:, 1]
        else:
            lower = np.asarray(joints.lower, dtype=float)
            upper = np.asarray(joints.upper, dtype=float)
        names = tuple(getattr(joints, "names", [f"arm_{i + 1}_joint" for i in range(len(axes))]))
        T_flange = np.asarray(getattr(joints, "T_flange", getattr(joints, "tool", np.eye(4))), float)
    else:
        recs = [j for j in joints if getattr(j, "type", "revolute") != "fixed"]
        if any(getattr(j, "type", "revolute") != "revolute" for j in recs):
            raise InvalidInput("the scene builder supports revolute arm joints only")
        origins = np.stack([np.asarray(j.origin, dtype=float) for j in recs])
        axes = np.stack([np.asarray(j.axis, dtype=float) for j in recs])
        lims = []
        for j in recs:
            lim = getattr(j, "limits", None)
            lim = lim() if callable(lim) else lim
            lims.append(lim if lim is not None else (getattr(j, "lower", -math.pi), getattr(j, "upper", math.pi)))
        lower = np.array([float(l[0]) for l in lims])
        upper = np.array([float(l[1]) for l in lims])
        names = tuple(getattr(j, "name", f"arm_{i + 1}_joint") for i, j in enumerate(recs))
        T_flange = np.asarray(getattr(arm, "T_flange", np.eye(4)), dtype=float)
    return ArmChain(names, origins, axes, lower, upper, T_flange)


@dataclass(frozen=True)
class CameraInfo:
    """A pinhole RGB-D camera of the scene (OpenCV optical frame, pixels, metres)."""

    name: str
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    T_world_camera: np.ndarray  # (4, 4), optical frame: x right, y down, z forward

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fovy_deg(self) -> float:
        """Vertical field of view in degrees (MuJoCo's camera parameter)."""
        return math.degrees(2.0 * math.atan(self.height / (2.0 * self.fy)))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready intrinsics (the demonstration-recording convention)."""
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "T_world_camera": self.T_world_camera.tolist(),
        }


@dataclass
class World:
    """A compiled scene: the MuJoCo model and every handle other stages need.

    Attributes:
        model: compiled ``mujoco.MjModel``.
        xml: the generated MJCF text (``model`` compiles from it).
        task: task name the world was built for.
        seed: clutter seed.
        cup_pose: (x, y, yaw) of the cup in the world frame (m, m, rad).
        camera: the Kinect-like camera (intrinsics, ``T_world_camera``).
        T_world_base: 4x4 pose of the arm base in the world.
        sites: role -> site name (see :data:`SITES`); arm sites only when ``has_arm``.
        appliance_joints: role -> joint name (see :data:`APPLIANCE_JOINTS`).
        arm_joints: names of the arm's joints (empty without the arm).
        arm_actuators: names of the arm's position servos, in joint order.
        gripper_actuators: names of the two finger servos.
        clutter: names of the clutter bodies.
        arm_home: the arm's initial joint angles (rad).
        chain: the arm chain the arm bodies were generated from (None without the arm).
    """

    model: Any
    xml: str
    task: str
    seed: int
    cup_pose: tuple[float, float, float]
    camera: CameraInfo
    T_world_base: np.ndarray
    sites: dict[str, str]
    appliance_joints: dict[str, str]
    arm_joints: tuple[str, ...] = ()
    arm_actuators: tuple[str, ...] = ()
    gripper_actuators: tuple[str, ...] = ()
    clutter: tuple[str, ...] = ()
    arm_home: np.ndarray = field(default_factory=lambda: np.zeros(0))
    chain: ArmChain | None = None

    @property
    def has_arm(self) -> bool:
        return bool(self.arm_joints)

    @property
    def T_flange_tcp(self) -> np.ndarray:
        """Fixed transform flange -> TCP (grasp centre between the fingers), metres."""
        T = np.eye(4)
        T[2, 3] = TCP_OFFSET
        return T

    def site_id(self, role: str) -> int:
        """MuJoCo id of the site playing ``role`` (a key of ``sites``)."""
        if role not in self.sites:
            raise InvalidInput(f"unknown site role {role!r}; known: {sorted(self.sites)}")
        return int(mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, self.sites[role]))

    def joint_id(self, name: str) -> int:
        jid = int(mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, name))
        if jid < 0:
            raise InvalidInput(f"no joint named {name!r} in the scene")
        return jid


# ---- small math helpers ----------------------------------------------------------------------


def _fmt(v: Sequence[float] | np.ndarray) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.ravel(v))


def _mat2quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


def look_at(eye: Sequence[float], target: Sequence[float], up: Sequence[float] = (0, 0, 1)) -> np.ndarray:
    """4x4 OpenCV-optical camera pose at ``eye`` looking at ``target`` (image up ~ ``up``)."""
    eye_a, tgt = np.asarray(eye, float), np.asarray(target, float)
    z = tgt - eye_a
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, np.array([1.0, 0.0, 0.0]))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye_a
    return T


def sample_cup_pose(
    rng: np.random.Generator, max_offset: float = CUP_MAX_OFFSET, task: str = "dispensing-water"
) -> tuple[float, float, float]:
    """Cup pose displaced uniformly by up to ``max_offset`` metres in x and y from the task's
    nominal pose and rotated uniformly about z (the issue's evaluation distribution)."""
    if not (0.0 <= max_offset <= 0.15):
        raise InvalidParameter(f"max_offset must be in [0, 0.15] m, got {max_offset}")
    nominal = layout(task).cup
    dx, dy = rng.uniform(-max_offset, max_offset, size=2)
    yaw = rng.uniform(-math.pi, math.pi)
    return (nominal[0] + float(dx), nominal[1] + float(dy), float(yaw))


# ---- MJCF generation -------------------------------------------------------------------------


def _val(v: Any) -> str:
    if isinstance(v, str):
        return v
    if isinstance(v, (int, float, np.floating, np.integer)):
        return f"{float(v):.6g}"
    return _fmt(v)


def _sub(parent: ET.Element, tag: str, **attrs: Any) -> ET.Element:
    return ET.SubElement(parent, tag, {k: _val(v) for k, v in attrs.items()})


def _geom(parent: ET.Element, cls: Mapping[str, str], **attrs: Any) -> ET.Element:
    g = _sub(parent, "geom", **attrs)
    for k, v in cls.items():
        g.set(k, v)
    return g


def _assets(root: ET.Element) -> None:
    asset = _sub(root, "asset")
    _sub(asset, "texture", name="grid", type="2d", builtin="checker", rgb1=(0.55, 0.5, 0.45), rgb2=(0.5, 0.45, 0.4), width=256, height=256)
    _sub(asset, "texture", name="wood", type="2d", builtin="flat", rgb1=(0.62, 0.48, 0.33), rgb2=(0.55, 0.42, 0.3), mark="random", random=0.15, width=512, height=512)
    _sub(asset, "material", name="floor", texture="grid", texrepeat=(6, 6))
    _sub(asset, "material", name="table", texture="wood", texrepeat=(2, 2))
    colours = {
        "pot": (0.85, 0.85, 0.82, 1), "pot_dark": (0.2, 0.2, 0.22, 1), "steel": (0.7, 0.72, 0.75, 1),
        "key_lock": (0.15, 0.55, 0.2, 1), "key_push": (0.95, 0.6, 0.1, 1), "cup": (0.92, 0.92, 0.95, 1),
        "cup_inner": (0.55, 0.6, 0.65, 1), "water": (0.35, 0.6, 0.95, 0.55), "micro": (0.9, 0.9, 0.9, 1),
        "glass": (0.15, 0.15, 0.18, 1), "button": (0.1, 0.1, 0.1, 1), "arm_blue": (0.1, 0.2, 0.6, 1),
        "arm_dark": (0.2, 0.2, 0.2, 1), "finger": (0.35, 0.35, 0.38, 1),
        "red": (0.85, 0.1, 0.1, 1), "blue": (0.1, 0.2, 0.85, 1), "yellow": (0.95, 0.85, 0.1, 1),
    }
    for name, rgba in colours.items():
        _sub(asset, "material", name=name, rgba=rgba, specular="0.3")


def _table(wb: ET.Element) -> None:
    _geom(wb, _ENV, name="floor", type="plane", size=(3, 3, 0.1), pos=(0, 0, -0.75), material="floor")
    hx, hy, hz = TABLE_HALF
    _geom(wb, _ENV, name="table_top", type="box", size=TABLE_HALF, pos=(TABLE_CENTRE[0], TABLE_CENTRE[1], -hz), material="table", friction=(0.8, 0.01, 0.001))
    for sx in (-1, 1):
        for sy in (-1, 1):
            _geom(wb, _VISUAL, type="box", size=(0.03, 0.03, 0.365), material="table",
                  pos=(TABLE_CENTRE[0] + sx * (hx - 0.05), TABLE_CENTRE[1] + sy * (hy - 0.05), -0.04 - 0.365))


def _spring_key(parent: ET.Element, name: str, pos: Sequence[float], half: Sequence[float], material: str, axis: Sequence[float] = (1, 0, 0)) -> None:
    """A spring-loaded key: a box on a slide joint pressed along ``axis`` (pos = key centre)."""
    key = _sub(parent, "body", name=f"{name}_body", pos=pos)
    _sub(key, "joint", name=f"{name}_slide", type="slide", axis=axis, range=(0, KEY_TRAVEL), limited="true",
         stiffness=250, springref=0, damping=4, armature=0.01)
    _geom(key, _ENV, name=f"{name}_geom", type="box", size=half, material=material, mass=0.01, friction=(1.0, 0.02, 0.001))
    # Site on the key's outer face centre (what a finger presses).
    ax = np.asarray(axis, float)
    face = -ax * float(np.dot(np.abs(ax), np.asarray(half, float)))
    _sub(key, "site", name=name, pos=face, size=(0.004,), rgba=(1, 0, 1, 0))


def _thermos(wb: ET.Element, pos: tuple[float, float] = POT_POS) -> None:
    px, py = pos
    pot = _sub(wb, "body", name="thermos_pot", pos=(px, py, 0))
    _geom(pot, _ENV, name="pot_body", type="cylinder", size=(POT_RADIUS, POT_HEIGHT / 2), pos=(0, 0, POT_HEIGHT / 2), material="pot")
    _geom(pot, _ENV, name="pot_base", type="cylinder", size=(POT_RADIUS + 0.008, 0.01), pos=(0, 0, 0.01), material="pot_dark")
    _geom(pot, _ENV, name="pot_lid", type="cylinder", size=(POT_RADIUS + 0.004, 0.015), pos=(0, 0, POT_HEIGHT + 0.015), material="pot_dark")
    _sub(pot, "site", name="pot", pos=(0, 0, POT_HEIGHT / 2), size=(0.01,), rgba=(0, 0, 0, 0))
    # Spout: a horizontal arm from the wall to the outlet, then a short downward nozzle.
    wall = -POT_RADIUS
    out_x = wall - SPOUT_LENGTH
    _geom(pot, _ENV, name="spout_arm", type="box", size=(SPOUT_LENGTH / 2 + 0.01, 0.015, 0.012), pos=(wall - SPOUT_LENGTH / 2 + 0.01, 0, SPOUT_HEIGHT + 0.02), material="pot_dark")
    _geom(pot, _ENV, name="spout_nozzle", type="cylinder", size=(0.011, 0.012), pos=(out_x, 0, SPOUT_HEIGHT + 0.012), material="steel")
    _sub(pot, "site", name="spout", pos=(out_x, 0, SPOUT_HEIGHT), size=(0.005,), rgba=(0, 0, 1, 0))
    # Water stream (visual only; its alpha is switched on while water flows).
    _geom(pot, _VISUAL, name="water_stream", type="cylinder", size=(0.005, SPOUT_HEIGHT / 2), pos=(out_x, 0, SPOUT_HEIGHT / 2), rgba=(0.35, 0.6, 0.95, 0.0))
    # Control panel above the spout with the two keys, pressed along +x (into the pot).
    panel_x = wall - 0.02
    _geom(pot, _ENV, name="key_panel", type="box", size=(0.02, 0.05, 0.03), pos=(panel_x, 0, PANEL_HEIGHT), material="pot_dark")
    key_half = (0.006, 0.012, 0.012)
    key_x = panel_x - 0.02 - key_half[0] + 0.001
    _spring_key(pot, "lock_key", (key_x, -0.028, PANEL_HEIGHT), key_half, "key_lock")
    _spring_key(pot, "push_key", (key_x, 0.028, PANEL_HEIGHT), key_half, "key_push")


def _cup(wb: ET.Element, pose: tuple[float, float, float]) -> None:
    x, y, yaw = pose
    quat = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    cup = _sub(wb, "body", name="cup", pos=(x, y, CUP_HEIGHT / 2 + 0.0005), quat=quat)
    _sub(cup, "freejoint", name="cup_free")
    # Collision: a solid cylinder (grasp contacts); visuals: the rim, the inside and a handle-less
    # marker stripe that makes the cup's yaw visible.
    _geom(cup, _ENV, name="cup_geom", type="cylinder", size=(CUP_RADIUS, CUP_HEIGHT / 2), material="cup", mass=CUP_MASS,
          friction=(1.0, 0.02, 0.002), condim="4")
    _geom(cup, _VISUAL, name="cup_inner", type="cylinder", size=(CUP_RADIUS - CUP_WALL, 0.0005), pos=(0, 0, CUP_HEIGHT / 2 - 0.0004), material="cup_inner")
    _geom(cup, _VISUAL, name="cup_stripe", type="box", size=(0.004, 0.012, CUP_HEIGHT / 2 - 0.01), pos=(CUP_RADIUS - 0.002, 0, 0), rgba=(0.2, 0.45, 0.8, 1))
    # Water inside (visual; its height follows the measured volume).
    _geom(cup, _VISUAL, name="cup_water", type="cylinder", size=(CUP_RADIUS - CUP_WALL - 0.0005, 0.0005), pos=(0, 0, -CUP_HEIGHT / 2 + 0.0005), material="water")
    _sub(cup, "site", name="cup", pos=(0, 0, 0), size=(0.005,), rgba=(0, 1, 0, 0))
    _sub(cup, "site", name="cup_rim", pos=(0, 0, CUP_HEIGHT / 2), size=(0.005,), rgba=(0, 1, 0, 0))


@dataclass(frozen=True)
class Layout:
    """Where the appliances stand for a task (world frame, metres).

    ``dispensing-water`` (and ``cooking-food``) use the thesis's kitchen-table layout. For
    ``open-microwave-door`` the oven stands straight in front of the robot with its control panel
    right of the hinge, so that the LWA3 can follow the handle's arc to 85 degrees; the thermos
    pot and the cup stand aside (``pot=None`` would leave the pot out).
    """

    pot: tuple[float, float] | None
    microwave: tuple[float, float]
    panel_right: bool  # control panel right (-y) of the door's hinge
    cup: tuple[float, float, float]
    clutter_regions: tuple[tuple[tuple[float, float], tuple[float, float]], ...]
    camera_eye: tuple[float, float, float] = CAMERA_POS
    camera_target: tuple[float, float, float] = CAMERA_TARGET


def layout(task: str) -> Layout:
    """The appliance layout of ``task`` (see :class:`Layout`)."""
    if task in ("open-microwave-door", "cooking-food"):
        return Layout((1.06, -0.45), (0.98, 0.12), True, (0.62, -0.30, 0.0),
                      (((0.30, 0.62), (-0.85, -0.52)), ((1.02, 1.20), (0.45, 0.85))),
                      camera_eye=(0.42, 0.14, 1.25), camera_target=(0.76, 0.14, 0.0))
    return Layout(POT_POS, MICRO_POS, False, CUP_NOMINAL, _CLUTTER_REGIONS)


def _microwave(wb: ET.Element, pos: tuple[float, float] = MICRO_POS, panel_right: bool = False) -> None:
    mx, my = pos
    hx, hy, hz = MICRO_HALF
    mw = _sub(wb, "body", name="microwave", pos=(mx, my, 0))
    wall = 0.01
    # Shell: back, top, bottom, two sides (an open-fronted box) and the control panel strip.
    _geom(mw, _ENV, name="mw_back", type="box", size=(wall, hy, hz), pos=(hx - wall, 0, hz), material="micro")
    _geom(mw, _ENV, name="mw_top", type="box", size=(hx, hy, wall), pos=(0, 0, 2 * hz - wall), material="micro")
    _geom(mw, _ENV, name="mw_bottom", type="box", size=(hx, hy, wall), pos=(0, 0, wall), material="micro")
    _geom(mw, _ENV, name="mw_left", type="box", size=(hx, wall, hz), pos=(0, hy - wall, hz), material="micro")
    _geom(mw, _ENV, name="mw_right", type="box", size=(hx, wall, hz), pos=(0, -hy + wall, hz), material="micro")
    panel_w = 0.05
    panel_y = -hy + panel_w if panel_right else hy - panel_w
    _geom(mw, _ENV, name="mw_panel", type="box", size=(0.01, panel_w, hz), pos=(-hx + 0.01, panel_y, hz), material="micro")
    _geom(mw, _VISUAL, name="mw_turntable", type="cylinder", size=(0.1, 0.003), pos=(0, -0.03, 2 * wall + 0.003), material="glass")
    # Door-release button on the panel (pressed along +x).
    _spring_key(mw, "microwave_button", (-hx - 0.006 + 0.001, panel_y, hz - 0.03), (0.006, 0.015, 0.01), "button")
    # Door: hinged on a vertical axis at its right (-y) edge, opens towards the robot.
    door_w = 2 * hy - 2 * panel_w
    hinge_y = -hy + (2 * panel_w if panel_right else 0.0)
    door = _sub(mw, "body", name="microwave_door", pos=(-hx - DOOR_THICK / 2, hinge_y, 0))
    _sub(door, "joint", name="door_hinge", type="hinge", axis=(0, 0, 1), range=(0, math.radians(110)), limited="true", damping=0.15, armature=0.005, frictionloss=0.02)
    _geom(door, _ENV, name="door_panel", type="box", size=(DOOR_THICK / 2, door_w / 2, hz - 0.005), pos=(0, door_w / 2, hz), material="micro", mass=0.8)
    _geom(door, _VISUAL, name="door_window", type="box", size=(0.001, door_w / 2 - 0.04, hz - 0.04), pos=(-DOOR_THICK / 2 - 0.001, door_w / 2 - 0.01, hz), material="glass")
    # Handle: a vertical bar standing off the door near its free (+y) edge.
    hy_h = door_w - 0.03
    _geom(door, _ENV, name="door_handle_bar", type="capsule", size=(HANDLE_RADIUS, 0.06), pos=(-DOOR_THICK / 2 - 0.03, hy_h, hz), material="steel", friction=(1.2, 0.02, 0.002))
    _geom(door, _ENV, name="door_handle_post1", type="box", size=(0.015, 0.005, 0.005), pos=(-DOOR_THICK / 2 - 0.015, hy_h, hz + 0.05), material="steel")
    _geom(door, _ENV, name="door_handle_post2", type="box", size=(0.015, 0.005, 0.005), pos=(-DOOR_THICK / 2 - 0.015, hy_h, hz - 0.05), material="steel")
    _sub(door, "site", name="door_handle", pos=(-DOOR_THICK / 2 - 0.03, hy_h, hz), size=(0.005,), rgba=(1, 0, 0, 0))
    _sub(mw, "site", name="door_hinge_site", pos=(-hx - DOOR_THICK / 2, hinge_y, hz), size=(0.005,), rgba=(1, 0, 0, 0))


# Candidate clutter regions (x range, y range) clear of the cup's sampling region, the pot, the
# microwave and the arm's paths.
_CLUTTER_REGIONS = (((0.96, 1.20), (-0.30, 0.22)), ((0.28, 0.62), (0.48, 0.85)), ((0.96, 1.20), (0.50, 0.85)))
_CLUTTER_KINDS = (
    ("red_cup", "cylinder", (0.034, 0.045), "red"),
    ("blue_box", "box", (0.03, 0.045, 0.035), "blue"),
    ("yellow_bottle", "cylinder", (0.028, 0.08), "yellow"),
    ("red_box", "box", (0.05, 0.025, 0.02), "red"),
    ("blue_cup", "cylinder", (0.035, 0.045), "blue"),
    ("yellow_box", "box", (0.025, 0.025, 0.05), "yellow"),
)


def _clutter(wb: ET.Element, rng: np.random.Generator, regions: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = _CLUTTER_REGIONS,
             pot: tuple[float, float] | None = POT_POS) -> tuple[str, ...]:
    placed: list[tuple[float, float, float]] = []
    names: list[str] = []
    for name, kind, size, mat in _CLUTTER_KINDS:
        radius = size[0] if kind == "cylinder" else math.hypot(size[0], size[1])
        half_h = size[1] if kind == "cylinder" else size[2]
        for _ in range(50):
            (x0, x1), (y0, y1) = regions[int(rng.integers(len(regions)))]
            x, y = rng.uniform(x0 + radius, x1 - radius), rng.uniform(y0 + radius, y1 - radius)
            if all(math.hypot(x - px, y - py) > radius + pr + 0.02 for px, py, pr in placed) and (pot is None or math.hypot(x - pot[0], y - pot[1]) > POT_RADIUS + radius + 0.03):
                break
        else:
            continue
        placed.append((x, y, radius))
        yaw = rng.uniform(-math.pi, math.pi)
        body = _sub(wb, "body", name=name, pos=(x, y, half_h + 0.0005), quat=(math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)))
        _sub(body, "freejoint", name=f"{name}_free")
        _geom(body, _ENV, name=f"{name}_geom", type=kind, size=size, material=mat, mass=0.15)
        names.append(name)
    return tuple(names)


def _camera(wb: ET.Element, eye: tuple[float, float, float] = CAMERA_POS, target: tuple[float, float, float] = CAMERA_TARGET) -> CameraInfo:
    T = look_at(eye, target)
    # MuJoCo camera frame: x right, y up, looks along -z  ->  optical frame flips y and z.
    R_mj = T[:3, :3] @ np.diag([1.0, -1.0, -1.0])
    cam = CameraInfo("kinect", CAMERA_WIDTH, CAMERA_HEIGHT, CAMERA_F, CAMERA_F, CAMERA_WIDTH / 2 - 0.5, CAMERA_HEIGHT / 2 - 0.5, T)
    _sub(wb, "camera", name=cam.name, pos=T[:3, 3], quat=_mat2quat(R_mj), fovy=cam.fovy_deg)
    # A second, oblique camera for the report's image strip (not a sensor).
    Tv = look_at((0.22, -0.62, 0.62), (0.70, 0.12, 0.12))
    _sub(wb, "camera", name="overview", pos=Tv[:3, 3], quat=_mat2quat(Tv[:3, :3] @ np.diag([1.0, -1.0, -1.0])), fovy=45)
    return cam


def _arm(root: ET.Element, wb: ET.Element, chain: ArmChain, T_world_base: np.ndarray) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    base = _sub(wb, "body", name="arm_base", pos=T_world_base[:3, 3], quat=_mat2quat(T_world_base[:3, :3]))
    col = 0.75 + float(T_world_base[2, 3])  # column from the floor (z = -0.75) up to the base
    if col > 0.01:
        _geom(wb, _ENV, name="arm_column", type="cylinder", size=(0.08, col / 2), pos=(T_world_base[0, 3], T_world_base[1, 3], -0.75 + col / 2), material="arm_dark")
    first = chain.origins[0][:3, 3]
    if np.linalg.norm(first) > 1e-6:  # pedestal from the base flange to the first joint
        _geom(base, _ARM, name="arm_pedestal", type="cylinder", size=(ARM_RADII[0], np.linalg.norm(first) / 2), pos=first / 2,
              quat=_mat2quat(_align_z(first)), material="arm_dark")
    parent = base
    joint_names, actuators = [], []
    n = chain.n
    for i in range(n):
        T = chain.origins[i]
        body = _sub(parent, "body", name=f"arm_link{i + 1}", pos=T[:3, 3], quat=_mat2quat(T[:3, :3]), gravcomp="1")
        name = chain.names[i]
        _sub(body, "joint", name=name, type="hinge", axis=chain.axes[i], range=(chain.lower[i], chain.upper[i]), limited="true",
             damping=2.0 * math.sqrt(ARM_KP[min(i, 6)] * 0.5), armature=0.05)
        joint_names.append(name)
        nxt = chain.origins[i + 1][:3, 3] if i + 1 < n else chain.T_last_flange[:3, 3]
        r = ARM_RADII[min(i, 6)]
        mat = "arm_blue" if i % 2 == 0 else "arm_dark"
        length = float(np.linalg.norm(nxt))
        mass = ARM_MASSES[min(i, 6)]
        if length > 1e-6:
            _geom(body, _ARM, name=f"arm_link{i + 1}_geom", type="capsule", fromto=np.concatenate([np.zeros(3), nxt * 0.999]), size=(r * 0.8,), material=mat, mass=mass)
        else:
            _geom(body, _ARM, name=f"arm_link{i + 1}_geom", type="sphere", size=(r,), material=mat, mass=mass)
        parent = body
    # Flange + gripper (fixed to the last link; fingers slide along the flange's y axis).
    Tf = chain.T_last_flange
    flange = _sub(parent, "body", name="gripper", pos=Tf[:3, 3], quat=_mat2quat(Tf[:3, :3]), gravcomp="1")
    _sub(flange, "site", name="flange", pos=(0, 0, 0), size=(0.005,), rgba=(0, 0, 0, 0))
    _geom(flange, _ARM, name="palm", type="box", size=(0.03, 0.045, PALM_LENGTH / 2), pos=(0, 0, PALM_LENGTH / 2), material="finger", mass=0.4)
    fingers = []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        f = _sub(flange, "body", name=f"finger_{side}", pos=(0, 0, PALM_LENGTH + FINGER_LENGTH / 2), gravcomp="1")
        jn = f"finger_{side}_slide"
        _sub(f, "joint", name=jn, type="slide", axis=(0, sign, 0), range=(0, FINGER_STROKE), limited="true", damping=20, armature=0.01)
        _geom(f, {"contype": "1", "conaffinity": "1"}, name=f"finger_{side}_geom", type="box", size=FINGER_HALF,
              pos=(0, sign * FINGER_HALF[1], 0), material="finger", mass=0.05, friction=(1.5, 0.05, 0.002), condim="6",
              solref=(0.005, 1), solimp=(0.95, 0.99, 0.001))
        fingers.append(jn)
    _sub(flange, "site", name="tcp", pos=(0, 0, TCP_OFFSET), size=(0.006,), rgba=(1, 1, 0, 0))
    _sub(flange, "site", name="fingertip", pos=(0, 0, FINGERTIP_OFFSET), size=(0.004,), rgba=(1, 1, 0, 0))
    # Actuators.
    act = _sub(root, "actuator")
    for i, jn in enumerate(joint_names):
        kp = ARM_KP[min(i, 6)]
        an = f"{jn}_servo"
        _sub(act, "position", name=an, joint=jn, kp=kp, ctrlrange=(chain.lower[i], chain.upper[i]), ctrllimited="true",
             forcerange=(-kp * 0.5, kp * 0.5), forcelimited="true")
        actuators.append(an)
    grip = []
    for jn in fingers:
        an = f"{jn}_servo"
        _sub(act, "position", name=an, joint=jn, kp=700, ctrlrange=(0, FINGER_STROKE), ctrllimited="true", forcerange=(-30, 30), forcelimited="true")
        grip.append(an)
    return tuple(joint_names), tuple(actuators), tuple(grip)


def _align_z(v: np.ndarray) -> np.ndarray:
    """Rotation matrix whose z axis points along ``v``."""
    z = v / np.linalg.norm(v)
    a = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


BASE_HEIGHT = -0.20  # arm base flange below the table top (m)


def default_base_pose() -> np.ndarray:
    """The arm base's default world pose: (0, 0, BASE_HEIGHT), axes aligned with the world."""
    T = np.eye(4)
    T[2, 3] = BASE_HEIGHT
    return T


def default_chain() -> ArmChain:
    """The arm chain from ``manualbot.kinematics.Arm.lwa3()`` (the IK model)."""
    try:
        from manualbot.kinematics import Arm
    except ImportError as err:  # the kinematics stage is not installed/built yet
        from manualbot.errors import ModelNotFound

        raise ModelNotFound(f"manualbot.kinematics.Arm is not available ({err}); pass chain= explicitly") from err
    return chain_from_arm(Arm.lwa3())


def build_world(
    task: str = "dispensing-water",
    cup_pose: tuple[float, float, float] | None = None,
    with_arm: bool = True,
    clutter: bool = True,
    seed: int = 0,
    *,
    chain: ArmChain | None = None,
    base_pose: np.ndarray | None = None,
    arm_home: Sequence[float] | None = None,
    extra_bodies: Sequence[str] = (),
    extra_assets: Sequence[str] = (),
    timestep: float = 0.002,
) -> World:
    """Build and compile the kitchen-table world.

    Args:
        task: one of :data:`TASKS` (recorded in the world; the scene is the same for all).
        cup_pose: (x, y, yaw) of the cup in the world frame (m, m, rad); default nominal
            (0.74, -0.02, 0). Must lie on the table, clear of the pot and the microwave.
        with_arm: add the LWA3 arm and gripper (False for the human demonstration).
        clutter: add look-alike objects, placed from ``seed``.
        seed: seed of the clutter placement.
        chain: arm chain (default: ``manualbot.kinematics.Arm.lwa3()``'s).
        base_pose: 4x4 world pose of the arm base (default: (0, 0, -0.20), see module doc).
        arm_home: initial joint angles (rad; default :data:`ARM_HOME`).
        extra_bodies: MJCF ``<body>`` fragments added to ``<worldbody>``.
        extra_assets: MJCF asset fragments (``<material>``, ``<texture>``, ``<mesh>``).
        timestep: physics step (s).

    Returns:
        The compiled :class:`World`.

    Raises:
        InvalidInput: unknown task, cup pose off the table or colliding with an appliance,
            malformed extra MJCF.
        InvalidParameter: bad timestep.
        ModelNotFound: ``with_arm`` without ``chain`` while ``manualbot.kinematics`` is missing.
    """
    if task not in TASKS:
        raise InvalidInput(f"unknown task {task!r}; known tasks: {', '.join(TASKS)}")
    if not (1e-4 <= timestep <= 0.01):
        raise InvalidParameter(f"timestep must be in [1e-4, 0.01] s, got {timestep}")
    pose = tuple(float(v) for v in (cup_pose if cup_pose is not None else layout(task).cup))
    if len(pose) != 3 or not all(math.isfinite(v) for v in pose):
        raise InvalidInput(f"cup_pose must be three finite numbers (x, y, yaw), got {cup_pose!r}")
    _check_cup_pose(pose, layout(task))
    T_base = default_base_pose() if base_pose is None else np.asarray(base_pose, dtype=float)
    if T_base.shape != (4, 4) or not np.all(np.isfinite(T_base)):
        raise InvalidInput("base_pose must be a finite 4x4 matrix")
    if with_arm and chain is None:
        chain = default_chain()

    root = ET.Element("mujoco", model=f"manualbot-{task}")
    _sub(root, "compiler", angle="radian", autolimits="true", inertiafromgeom="true")
    opt = _sub(root, "option", timestep=timestep, cone="elliptic", impratio=10, integrator="implicitfast")
    _sub(opt, "flag", multiccd="enable")
    vis = _sub(root, "visual")
    _sub(vis, "headlight", ambient=(0.35, 0.35, 0.35), diffuse=(0.4, 0.4, 0.4))
    _sub(vis, "global", offwidth=CAMERA_WIDTH * 2, offheight=CAMERA_HEIGHT * 2)
    _sub(vis, "quality", shadowsize=2048)
    _sub(vis, "map", znear=0.01, zfar=20)
    _assets(root)
    asset = root.find("asset")
    assert asset is not None
    for frag in extra_assets:
        asset.append(_parse_fragment(frag, "extra_assets"))
    wb = _sub(root, "worldbody")
    _sub(wb, "light", name="ceiling", pos=(0.5, 0, 2.5), dir=(0, 0, -1), diffuse=(0.7, 0.7, 0.7), castshadow="true")
    _sub(wb, "light", name="fill", pos=(-0.5, -1, 2), dir=(0.4, 0.4, -1), diffuse=(0.3, 0.3, 0.3), castshadow="false")
    _table(wb)
    lay = layout(task)
    if lay.pot is not None:
        _thermos(wb, lay.pot)
    _cup(wb, pose)  # type: ignore[arg-type]
    _microwave(wb, lay.microwave, lay.panel_right)
    cam = _camera(wb, lay.camera_eye, lay.camera_target)
    clutter_names = _clutter(wb, np.random.default_rng(seed), lay.clutter_regions, lay.pot) if clutter else ()
    arm_joints: tuple[str, ...] = ()
    arm_act: tuple[str, ...] = ()
    grip_act: tuple[str, ...] = ()
    if with_arm:
        assert chain is not None
        arm_joints, arm_act, grip_act = _arm(root, wb, chain, T_base)
    for frag in extra_bodies:
        wb.append(_parse_fragment(frag, "extra_bodies"))
    # Moving appliance parts do not collide with the housings they are mounted in.
    contact = _sub(root, "contact")
    pairs = [("microwave", "microwave_button_body"), ("microwave", "microwave_door")]
    if lay.pot is not None:
        pairs += [("thermos_pot", "lock_key_body"), ("thermos_pot", "push_key_body")]
    for b1, b2 in pairs:
        _sub(contact, "exclude", body1=b1, body2=b2)
    # Weld-free latch of the microwave door (runtime switches it off when the button is pressed).
    eq = _sub(root, "equality")
    _sub(eq, "joint", name="door_latch", joint1="door_hinge", polycoef=(0, 0, 0, 0, 0))
    xml = ET.tostring(root, encoding="unicode")
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as err:
        raise InvalidInput(f"the scene does not compile (check extra_bodies/extra_assets): {err}") from err
    home = np.asarray(arm_home if arm_home is not None else ARM_HOME[: len(arm_joints)], dtype=float)
    if with_arm and home.shape != (len(arm_joints),):
        raise InvalidInput(f"arm_home must have {len(arm_joints)} angles, got shape {home.shape}")
    pot_roles = () if layout(task).pot is not None else ("spout", "lock_key", "push_key", "pot")
    sites = {k: v for k, v in SITES.items() if (with_arm or k not in ("tcp", "fingertip", "flange")) and k not in pot_roles}
    joints = {k: v for k, v in APPLIANCE_JOINTS.items() if k not in pot_roles}
    return World(
        model=model, xml=xml, task=task, seed=seed, cup_pose=pose,  # type: ignore[arg-type]
        camera=cam, T_world_base=T_base, sites=sites, appliance_joints=joints,
        arm_joints=arm_joints, arm_actuators=arm_act, gripper_actuators=grip_act,
        clutter=clutter_names, arm_home=home if with_arm else np.zeros(0), chain=chain if with_arm else None,
    )


def _check_cup_pose(pose: tuple[float, ...], lay: Layout) -> None:
    x, y, _ = pose
    hx, hy, _ = TABLE_HALF
    if not (TABLE_CENTRE[0] - hx + CUP_RADIUS <= x <= TABLE_CENTRE[0] + hx - CUP_RADIUS and abs(y) <= hy - CUP_RADIUS):
        raise InvalidInput(f"cup_pose ({x:.3f}, {y:.3f}) is off the table")
    if lay.pot is not None and math.hypot(x - lay.pot[0], y - lay.pot[1]) < POT_RADIUS + SPOUT_LENGTH + CUP_RADIUS - 0.02 and x > lay.pot[0] - POT_RADIUS - SPOUT_LENGTH - CUP_RADIUS:
        raise InvalidInput(f"cup_pose ({x:.3f}, {y:.3f}) overlaps the thermos pot")
    mx, my = lay.microwave
    if abs(x - mx) < MICRO_HALF[0] + CUP_RADIUS + 0.05 and abs(y - my) < MICRO_HALF[1] + CUP_RADIUS:
        raise InvalidInput(f"cup_pose ({x:.3f}, {y:.3f}) overlaps the microwave oven")
    if x < TABLE_CENTRE[0] - hx + CUP_RADIUS:
        raise InvalidInput(f"cup_pose ({x:.3f}, {y:.3f}) overlaps the arm's base")


def _parse_fragment(text: str, what: str) -> ET.Element:
    try:
        return ET.fromstring(text)
    except ET.ParseError as err:
        raise InvalidInput(f"{what}: not well-formed MJCF: {err}") from err


__all__ = [
    "TASKS", "SITES", "APPLIANCE_JOINTS", "CUP_NOMINAL", "CUP_MAX_OFFSET", "CUP_RADIUS", "CUP_HEIGHT",
    "TCP_OFFSET", "FINGERTIP_OFFSET", "FINGER_STROKE", "KEY_TRAVEL", "KEY_PRESSED_FRACTION",
    "ArmChain", "CameraInfo", "World", "build_world", "chain_from_arm", "default_chain", "look_at", "sample_cup_pose",
]
