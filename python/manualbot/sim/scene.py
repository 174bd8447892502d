"""MuJoCo world builder: the kitchen table, a task folder's appliances and objects, clutter, Kinect and LWA3 arm.

``build_world(...)`` generates an MJCF document and compiles it into a :class:`World`: the
``mujoco.MjModel`` plus every name and transform another stage needs (camera intrinsics,
``T_world_camera``, ``T_world_base``, the compiled names of parts, actuators and joints). The
running physics (the task's declared appliance behaviour, rendering) lives in
:mod:`manualbot.sim.runtime`.

Frames and units (metres, radians, kilograms):

- **world** = the table frame: origin on the table-top plane (z = 0) straight above the arm's
  base, z up, x forward (towards the appliances), y to the left. The arm stands on a pedestal
  beside the table with its base flange 0.20 m below the table top (shoulder 0.10 m above it,
  so a horizontal side grasp reaches the objects' region): ``World.T_world_base`` is a
  translation by (0, 0, -0.20) unless ``base_pose`` says otherwise. IK works in the base frame.
- **camera** (``T_world_camera``) uses the OpenCV/Kinect *optical* convention: x right, y down,
  z along the viewing direction, so ``[u, v, 1] ~ K @ p_camera`` with pixel centres at integer
  coordinates (``cx = W/2 - 0.5``). Depth images from :meth:`SimWorld.render` are planar z-depth
  in metres (the Kinect convention), not ray length.

What stands on the table comes from a task folder (:mod:`manualbot.task_folder`): each
appliance's MJCF model placed at its placement (its names prefixed with ``"<appliance>/"``), the
loose objects built from their declared shapes (a container gets an opening and a liquid level),
the camera aimed as the task says, and clutter in the task's clutter regions:

- distractors (the task's ``distractors``): look-alikes of the task's objects (their shape in
  another colour, their colour in another shape), bodies ``"distractor/<name>"``, placed like the
  objects (drawn from their ranges, clear of everything by :data:`DISTRACTOR_GAP`).
- clutter (``clutter=True``): look-alike objects in the glove markers' colours (red, blue, yellow)
  and cups of other colours, placed at random from ``seed`` clear of the appliances and objects.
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
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

import manualbot.sim  # noqa: F401  (selects the headless GL back end before mujoco loads)
from manualbot.appliance_model import appliance_footprint, appliance_radius, merge_appliance
from manualbot.errors import InvalidInput, InvalidParameter
from manualbot.kinematics import Arm, matrix_to_quaternion
from manualbot.robot.camera import CameraInfo, look_at
from manualbot.robot.gripper import FINGER_HALF, FINGER_LENGTH, FINGER_STROKE, FINGERTIP_OFFSET, PALM_LENGTH, TCP_OFFSET
from manualbot.task_folder import ObjectSpec, PartSpec, TaskSpec, load_task

import mujoco


# ---- geometry constants (metres) -----------------------------------------------------------
TABLE_HALF = (0.58, 0.95, 0.02)  # half extents of the table top slab
TABLE_CENTRE = (0.68, 0.0)
KEY_PRESSED_FRACTION = 0.6  # a key counts as pressed beyond this fraction of its travel
CONTAINER_WALL = 0.004  # wall thickness of container objects (m)
CAMERA_WIDTH = 640
CAMERA_HEIGHT = 480
CAMERA_F = 525.0  # Kinect v1 focal length (px)
CAMERA_POS = (0.45, -0.05, 1.25)
CAMERA_TARGET = (0.80, -0.05, 0.0)
#: Horizontal distance (m) from the arm base's vertical axis within which the LWA3 works on a part
#: or an object: 0.62-0.86 m with the tool horizontal and radial, 0.56-0.82 m 30 deg off radial.
REACH_BAND = (0.56, 0.86)
PRESS_STANDOFF = 0.06  # m: the finger tips back off this far along a key's axis before pressing it
REACH_MARGIN = 0.01  # m kept from the arm's wrist-distance limits when judging a press reachable
DISTRACTOR_GAP = 0.04  # m between a distractor and anything else (their clusters stay apart)

# Gripper (Taiyo ESG1-like parallel fingers) in the flange frame: z = approach direction.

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
    def from_arm(cls, arm: Arm) -> ArmChain:
        """Build from a :class:`manualbot.kinematics.Arm` (its movable joints and tool frame)."""
        return chain_from_arm(arm)


def chain_from_arm(arm: Arm) -> ArmChain:
    """Convert a :class:`manualbot.kinematics.Arm` into an :class:`ArmChain`: its movable
    joints (fixed URDF joints are folded into them) and its ``T_flange``; revolute joints only."""
    joints = arm.joints
    if any(j.type != "revolute" for j in joints):
        raise InvalidInput("the scene builder supports revolute arm joints only, got "
                           + ", ".join(f"{j.name} ({j.type})" for j in joints if j.type != "revolute"))
    return ArmChain(tuple(j.name for j in joints), np.stack([np.asarray(j.origin, float) for j in joints]),
                    np.stack([np.asarray(j.axis, float) for j in joints]), np.array([j.lower for j in joints], float),
                    np.array([j.upper for j in joints], float), np.asarray(arm.T_flange, float))


@dataclass
class World:
    """A compiled scene: the MuJoCo model and every handle other stages need.

    Names in the compiled model: an appliance's own names are prefixed with ``"<appliance>/"``
    (so two appliances may both call a material ``steel``); a loose object is the body
    ``"<object>"`` with sites ``"<object>"`` (its centre) and ``"<object>/rim"`` (the centre of
    its top). Use :meth:`part_site` / :meth:`part_joint` to find a task part's site and joint.

    Attributes:
        model: compiled ``mujoco.MjModel``.
        xml: the generated MJCF text (``model`` compiles from it).
        task: the task folder the world was built from.
        seed: clutter seed.
        placements: name -> (x, y, yaw) of every appliance, loose object and distractor (m, m, rad).
        camera: the Kinect-like camera (intrinsics, ``T_world_camera``).
        T_world_base: 4x4 pose of the arm base in the world.
        arm_joints: names of the arm's joints (empty without the arm).
        arm_actuators: names of the arm's position servos, in joint order.
        gripper_actuators: names of the two finger servos.
        clutter: names of the clutter bodies.
        arm_home: the arm's initial joint angles (rad).
        chain: the arm chain the arm bodies were generated from (None without the arm).
    """

    model: mujoco.MjModel
    xml: str
    task: TaskSpec
    seed: int
    placements: dict[str, tuple[float, float, float]]
    camera: CameraInfo
    T_world_base: np.ndarray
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

    def part_site(self, part: str) -> str:
        """Compiled name of a task part's site."""
        p = self._part(part)
        return f"{p.appliance}/{p.site}"

    def part_joint(self, part: str) -> str:
        """Compiled name of a task part's joint."""
        p = self._part(part)
        if p.joint is None:
            raise InvalidInput(f"part {part!r} has no joint")
        return f"{p.appliance}/{p.joint}"

    def _part(self, part: str) -> PartSpec:
        if part not in self.task.parts:
            raise InvalidInput(f"unknown part {part!r}; the task has: {sorted(self.task.parts)}")
        return self.task.parts[part]

    def site_id(self, name: str) -> int:
        """MuJoCo id of the site ``name`` (a compiled name, e.g. from :meth:`part_site`)."""
        sid = int(mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, name))
        if sid < 0:
            raise InvalidInput(f"no site named {name!r} in the scene")
        return sid

    def joint_id(self, name: str) -> int:
        jid = int(mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, name))
        if jid < 0:
            raise InvalidInput(f"no joint named {name!r} in the scene")
        return jid


# ---- small math helpers ----------------------------------------------------------------------


def _fmt(v: Sequence[float] | np.ndarray) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.ravel(v))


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
        "arm_blue": (0.1, 0.2, 0.6, 1),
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


_CLUTTER_KINDS = (
    ("red_cup", "cylinder", (0.034, 0.045), "red"),
    ("blue_box", "box", (0.03, 0.045, 0.035), "blue"),
    ("yellow_bottle", "cylinder", (0.028, 0.08), "yellow"),
    ("red_box", "box", (0.05, 0.025, 0.02), "red"),
    ("blue_cup", "cylinder", (0.035, 0.045), "blue"),
    ("yellow_box", "box", (0.025, 0.025, 0.05), "yellow"),
)


def _clutter(wb: ET.Element, rng: np.random.Generator, regions: tuple[tuple[tuple[float, float], tuple[float, float]], ...],
             keep_out: Sequence[tuple[float, float, float]] = ()) -> tuple[str, ...]:
    """Look-alike objects in the glove markers' colours, placed at random in ``regions`` and
    clear of the ``keep_out`` circles (x, y, radius)."""
    placed: list[tuple[float, float, float]] = []
    names: list[str] = []
    for name, kind, size, mat in _CLUTTER_KINDS:
        radius = size[0] if kind == "cylinder" else math.hypot(size[0], size[1])
        half_h = size[1] if kind == "cylinder" else size[2]
        for _ in range(50):
            (x0, x1), (y0, y1) = regions[int(rng.integers(len(regions)))]
            x, y = rng.uniform(x0 + radius, x1 - radius), rng.uniform(y0 + radius, y1 - radius)
            if all(math.hypot(x - px, y - py) > radius + pr + 0.02 for px, py, pr in placed) and all(
                    math.hypot(x - kx, y - ky) > kr + radius + 0.03 for kx, ky, kr in keep_out):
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
    _sub(wb, "camera", name=cam.name, pos=T[:3, 3], quat=matrix_to_quaternion(R_mj), fovy=cam.fovy_deg)
    # A second, oblique camera for the report's image strip (not a sensor).
    Tv = look_at((0.22, -0.62, 0.62), (0.70, 0.12, 0.12))
    _sub(wb, "camera", name="overview", pos=Tv[:3, 3], quat=matrix_to_quaternion(Tv[:3, :3] @ np.diag([1.0, -1.0, -1.0])), fovy=45)
    return cam


def _arm(root: ET.Element, wb: ET.Element, chain: ArmChain, T_world_base: np.ndarray) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    base = _sub(wb, "body", name="arm_base", pos=T_world_base[:3, 3], quat=matrix_to_quaternion(T_world_base[:3, :3]))
    col = 0.75 + float(T_world_base[2, 3])  # column from the floor (z = -0.75) up to the base
    if col > 0.01:
        _geom(wb, _ENV, name="arm_column", type="cylinder", size=(0.08, col / 2), pos=(T_world_base[0, 3], T_world_base[1, 3], -0.75 + col / 2), material="arm_dark")
    first = chain.origins[0][:3, 3]
    if np.linalg.norm(first) > 1e-6:  # pedestal from the base flange to the first joint
        _geom(base, _ARM, name="arm_pedestal", type="cylinder", size=(ARM_RADII[0], np.linalg.norm(first) / 2), pos=first / 2,
              quat=matrix_to_quaternion(_align_z(first)), material="arm_dark")
    parent = base
    joint_names, actuators = [], []
    n = chain.n
    for i in range(n):
        T = chain.origins[i]
        body = _sub(parent, "body", name=f"arm_link{i + 1}", pos=T[:3, 3], quat=matrix_to_quaternion(T[:3, :3]), gravcomp="1")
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
    flange = _sub(parent, "body", name="gripper", pos=Tf[:3, 3], quat=matrix_to_quaternion(Tf[:3, :3]), gravcomp="1")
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
    return chain_from_arm(Arm.lwa3())


def build_world(
    task: TaskSpec | str,
    placements: Mapping[str, tuple[float, float, float]] | None = None,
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
    """Build and compile the kitchen-table world of a task folder.

    Args:
        task: a loaded task (:func:`manualbot.task_folder.load_task`) or a task name/folder.
        placements: name -> (x, y, yaw) (m, m, rad) for appliances and loose objects; the rest
            stand at their nominal placement. Each must lie on the table, clear of the others.
        with_arm: add the LWA3 arm and gripper (False for the human demonstration).
        clutter: add look-alike objects in the task's clutter regions, placed from ``seed``.
        seed: seed of the clutter placement.
        chain: arm chain (default: ``manualbot.kinematics.Arm.lwa3()``'s).
        base_pose: 4x4 world pose of the arm base (default: (0, 0, -0.20), see module doc).
        arm_home: initial joint angles (rad; default :data:`ARM_HOME`).
        extra_bodies: MJCF ``<body>`` fragments added to ``<worldbody>``.
        extra_assets: MJCF asset fragments (``<material>``, ``<texture>``, ``<mesh>``).
        timestep: physics step (s).

    Raises:
        InvalidInput: unknown placement name, a placement off the table or overlapping another,
            malformed extra MJCF, a model that does not compile.
        InvalidParameter: bad timestep.
    """
    spec = task if isinstance(task, TaskSpec) else load_task(task)
    if not (1e-4 <= timestep <= 0.01):
        raise InvalidParameter(f"timestep must be in [1e-4, 0.01] s, got {timestep}")
    poses = nominal_placements(spec)
    for name, pose in (placements or {}).items():
        if name not in poses:
            raise InvalidInput(f"unknown placement {name!r}; the task places: {sorted(poses)}")
        pose = tuple(float(v) for v in pose)
        if len(pose) != 3 or not all(math.isfinite(v) for v in pose):
            raise InvalidInput(f"placement of {name!r} must be three finite numbers (x, y, yaw), got {pose!r}")
        poses[name] = pose  # type: ignore[assignment]
    _check_placements(spec, poses)
    T_base = default_base_pose() if base_pose is None else np.asarray(base_pose, dtype=float)
    if T_base.shape != (4, 4) or not np.all(np.isfinite(T_base)):
        raise InvalidInput("base_pose must be a finite 4x4 matrix")
    if with_arm and chain is None:
        chain = default_chain()

    root = ET.Element("mujoco", model=f"manualbot-{spec.name}")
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
    for name, app in spec.appliances.items():
        merge_appliance(root, app, poses[name])
    for name, obj in spec.objects.items():
        _loose_object(root, wb, obj, poses[name])
    for name, obj in spec.distractors.items():
        _loose_object(root, wb, replace(obj, name=f"distractor/{name}"), poses[name])
    cam = _camera(wb, spec.scene.camera_eye, spec.scene.camera_target)
    keep_out = [(poses[n][0], poses[n][1], appliance_radius(a)) for n, a in spec.appliances.items()]
    keep_out += [(poses[n][0], poses[n][1], o.radius + 0.03) for n, o in {**spec.objects, **spec.distractors}.items()]
    clutter_names = _clutter(wb, np.random.default_rng(seed), spec.scene.clutter_regions, keep_out) if clutter else ()
    arm_joints: tuple[str, ...] = ()
    arm_act: tuple[str, ...] = ()
    grip_act: tuple[str, ...] = ()
    if with_arm:
        assert chain is not None
        arm_joints, arm_act, grip_act = _arm(root, wb, chain, T_base)
    for frag in extra_bodies:
        wb.append(_parse_fragment(frag, "extra_bodies"))
    xml = ET.tostring(root, encoding="unicode")
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as err:
        raise InvalidInput(f"the scene of task {spec.name!r} does not compile (its models, extra_bodies/extra_assets): {err}") from err
    home = np.asarray(arm_home if arm_home is not None else ARM_HOME[: len(arm_joints)], dtype=float)
    if with_arm and home.shape != (len(arm_joints),):
        raise InvalidInput(f"arm_home must have {len(arm_joints)} angles, got shape {home.shape}")
    return World(
        model=model, xml=xml, task=spec, seed=seed, placements=poses, camera=cam, T_world_base=T_base,
        arm_joints=arm_joints, arm_actuators=arm_act, gripper_actuators=grip_act,
        clutter=clutter_names, arm_home=home if with_arm else np.zeros(0), chain=chain if with_arm else None,
    )


# ---- appliances and objects from the task folder -----------------------------------------------

def _corners(rect: tuple[float, float, float, float], pose: tuple[float, float, float]) -> np.ndarray:
    x0, x1, y0, y1 = rect
    c, s = math.cos(pose[2]), math.sin(pose[2])
    local = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    return local @ np.array([[c, s], [-s, c]]) + np.array(pose[:2])


def _rectangles_overlap(a: np.ndarray, b: np.ndarray, gap: float) -> bool:
    """Separating-axis test of two convex quadrilaterals (4, 2), ``gap`` m of clearance."""
    for poly in (a, b):
        for i in range(4):
            e = poly[(i + 1) % 4] - poly[i]
            n = np.array([-e[1], e[0]]) / max(float(np.hypot(*e)), 1e-12)
            pa, pb = a @ n, b @ n
            if pa.max() + gap <= pb.min() or pb.max() + gap <= pa.min():
                return False
    return True


def _loose_object(root: ET.Element, wb: ET.Element, obj: ObjectSpec, pose: tuple[float, float, float]) -> None:
    x, y, yaw = pose
    h = obj.height
    asset = root.find("asset")
    assert asset is not None
    mat = f"{obj.name}/material"
    _sub(asset, "material", name=mat, rgba=obj.rgba, specular="0.3")
    body = _sub(wb, "body", name=obj.name, pos=(x, y, h / 2 + 0.0005), quat=(math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)))
    _sub(body, "freejoint", name=f"{obj.name}/free")
    s = obj.shape
    contact = {"friction": (1.0, 0.02, 0.002), "condim": "4", "mass": obj.mass}
    if s.type == "cylinder":
        _geom(body, _ENV, name=f"{obj.name}/geom", type="cylinder", size=(s.radius, h / 2), material=mat, **contact)
    elif s.type == "box":
        _geom(body, _ENV, name=f"{obj.name}/geom", type="box", size=tuple(v / 2 for v in s.size), material=mat, **contact)
    else:
        assert s.mesh is not None
        _sub(asset, "mesh", name=f"{obj.name}/mesh", file=str(s.mesh), scale=(s.scale, s.scale, s.scale))
        _geom(body, _ENV, name=f"{obj.name}/geom", type="mesh", mesh=f"{obj.name}/mesh", pos=(0, 0, -h / 2), material=mat, **contact)
    if obj.capacity_ml is not None:
        # a container: its opening (visual disc) and the liquid inside (height follows the volume)
        inner = obj.radius - CONTAINER_WALL
        _geom(body, _VISUAL, name=f"{obj.name}/inner", type="cylinder", size=(inner, 0.0005), pos=(0, 0, h / 2 - 0.0004), rgba=(0.55, 0.6, 0.65, 1))
        _geom(body, _VISUAL, name=f"{obj.name}/liquid", type="cylinder", size=(inner - 0.0005, 0.0005), pos=(0, 0, -h / 2 + 0.0005),
              rgba=(0.35, 0.6, 0.95, 0.55))
    _sub(body, "site", name=obj.name, pos=(0, 0, 0), size=(0.005,), rgba=(0, 1, 0, 0))
    _sub(body, "site", name=f"{obj.name}/rim", pos=(0, 0, h / 2), size=(0.005,), rgba=(0, 1, 0, 0))


def nominal_placements(spec: TaskSpec) -> dict[str, tuple[float, float, float]]:
    """Name -> nominal (x, y, yaw) of every appliance, loose object and distractor of the task."""
    things = [*spec.appliances.values(), *spec.objects.values(), *spec.distractors.values()]
    return {t.name: (t.placement.xy[0], t.placement.xy[1], t.placement.yaw) for t in things}


def part_sites_local(spec: TaskSpec) -> dict[str, tuple[str, np.ndarray]]:
    """Part name -> (its appliance, its site's pose (4, 4) in the appliance's frame, joints at
    their initial values), m: from the appliance's model compiled on its own."""
    out: dict[str, tuple[str, np.ndarray]] = {}
    for name, app in spec.appliances.items():
        root = ET.Element("mujoco")
        _sub(root, "compiler", angle="radian", autolimits="true")
        _sub(root, "worldbody")
        merge_appliance(root, app, (0.0, 0.0, 0.0))
        model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        for pn, p in spec.parts.items():
            if p.appliance == name:
                sid = model.site(f"{name}/{p.site}").id
                T = np.eye(4)
                T[:3, :3], T[:3, 3] = data.site_xmat[sid].reshape(3, 3), data.site_xpos[sid]
                out[pn] = (name, T)
    return out


def _at(pose: tuple[float, float, float], local: np.ndarray) -> np.ndarray:
    """World pose (4, 4) of a pose ``local`` given in the frame of a thing standing at ``pose``."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    T = np.array([[c, -s, 0.0, pose[0]], [s, c, 0.0, pose[1]], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    return T @ local


def wrist_limits(chain: ArmChain) -> tuple[np.ndarray, float, float, float]:
    """A 7-joint S-R-S arm's (the LWA3's) shoulder position (base frame, m), the wrist centre's
    nearest and farthest distance from it (the elbow at its limit, stretched) and the wrist
    centre's distance behind the flange, m."""
    if chain.n != 7:
        raise InvalidInput(f"the wrist reach is worked out for a 7-joint S-R-S arm, got {chain.n} joints")
    T, p = np.eye(4), []
    for origin in chain.origins:
        T = T @ origin
        p.append(T[:3, 3].copy())
    flange = (T @ chain.T_last_flange)[:3, 3]
    upper, fore = float(np.linalg.norm(p[3] - p[1])), float(np.linalg.norm(p[5] - p[3]))
    bend = float(max(abs(chain.lower[3]), abs(chain.upper[3])))
    near = math.sqrt(max(upper ** 2 + fore ** 2 + 2 * upper * fore * math.cos(bend), 0.0))
    return p[1], near, upper + fore, float(np.linalg.norm(flange - p[5]))


def reach_fault(spec: TaskSpec, poses: Mapping[str, tuple[float, float, float]],
                sites: Mapping[str, tuple[str, np.ndarray]]) -> str | None:
    """Why the arm (at its default base and chain) could not work in this layout, or None: a
    part's site (``sites`` from :func:`part_sites_local`) or an object outside :data:`REACH_BAND`,
    a key pressed sideways whose press (finger tips from :data:`PRESS_STANDOFF` before its face to
    its press depth past it, the tool along its axis) puts the wrist centre beyond the arm's reach
    (:func:`wrist_limits`),
    or a distractor standing where an object is to be set down or inserted."""
    lo, hi = REACH_BAND
    posed = {pn: _at(poses[a], local) for pn, (a, local) in sites.items()}
    where = {pn: T[:2, 3] for pn, T in posed.items()}
    where.update({n: np.asarray(poses[n][:2]) for n in spec.objects})
    for name, xy in where.items():
        r = float(np.hypot(*xy))
        if not lo <= r <= hi:
            return f"{name} at {r:.3f} m from the arm's axis, outside its reach {lo}-{hi} m"
    shoulder_base, near, far, behind = wrist_limits(default_chain())
    shoulder = (default_base_pose() @ np.append(shoulder_base, 1.0))[:3]
    for pn, T in posed.items():
        press = spec.parts[pn].press
        if press is None or not spec.parts[pn].pressable:
            continue
        d = T[:3, :3] @ np.asarray(press.axis)
        if abs(d[2]) > 0.5:  # pressed from above: the tool may stand at a slant, the wrist anywhere over it
            continue
        for tip in (-PRESS_STANDOFF, press.depth):  # the wrist centre lies behind the finger tips
            dist = float(np.linalg.norm(T[:3, 3] + (tip - FINGERTIP_OFFSET - behind) * d - shoulder))
            if not near + REACH_MARGIN <= dist <= far - REACH_MARGIN:
                return (f"pressing {pn} puts the wrist {dist:.3f} m from the shoulder, outside the arm's "
                        f"{near + REACH_MARGIN:.3f}-{far - REACH_MARGIN:.3f} m")
    widest = max((o.radius for o in spec.objects.values()), default=0.0)
    for dn, d in spec.distractors.items():
        for pn, p in spec.parts.items():
            if (p.place is not None or p.insert is not None) and pn in where:
                if float(np.hypot(*(where[pn] - np.asarray(poses[dn][:2])))) < d.radius + widest + DISTRACTOR_GAP:
                    return f"distractor {dn} stands where objects go ({pn})"
    return None


def sample_placements(spec: TaskSpec, rng: np.random.Generator, tries: int = 400) -> dict[str, tuple[float, float, float]]:
    """Placements drawn uniformly within each thing's randomisation range around its nominal
    pose (x and y within +-``xy_range``, yaw within +-``yaw_range``), redrawn until nothing
    overlaps and the arm reaches every part and object (:func:`reach_fault`); appliances are
    drawn first, then objects, then distractors."""
    out: dict[str, tuple[float, float, float]] = {}
    items = [(t.name, t.placement) for t in (*spec.appliances.values(), *spec.objects.values(), *spec.distractors.values())]
    sites = part_sites_local(spec)
    last = ""
    for _ in range(tries):
        for name, pl in items:
            dx, dy = rng.uniform(-pl.xy_range, pl.xy_range, size=2) if pl.xy_range > 0 else (0.0, 0.0)
            dyaw = rng.uniform(-pl.yaw_range, pl.yaw_range) if pl.yaw_range > 0 else 0.0
            out[name] = (pl.xy[0] + float(dx), pl.xy[1] + float(dy), pl.yaw + float(dyaw))
        try:
            _check_placements(spec, out)
        except InvalidInput as err:
            last = str(err)
            continue
        fault = reach_fault(spec, out, sites)
        if fault is None:
            return out
        last = fault
    raise InvalidInput(f"task {spec.name!r}: no placement in {tries} draws is clear of overlaps and in the arm's reach "
                       f"(ranges too wide?); the last draw: {last}")


def _check_placements(spec: TaskSpec, poses: Mapping[str, tuple[float, float, float]]) -> None:
    hx, hy, _ = TABLE_HALF
    rects: list[tuple[str, np.ndarray]] = []
    for name, app in spec.appliances.items():
        rects.append((name, _corners(appliance_footprint(app), poses[name])))
    for name, obj in {**spec.objects, **spec.distractors}.items():
        hx_o, hy_o = (obj.radius, obj.radius) if obj.shape.type == "cylinder" else (0.5 * obj.shape.size[0], 0.5 * obj.shape.size[1])
        if obj.shape.type == "mesh":
            hx_o = hy_o = max(hx_o, hy_o)  # a mesh's origin need not be its box's centre
        g = (DISTRACTOR_GAP - 0.01) if name in spec.distractors else 0.0  # the overlap test keeps 0.01 m itself
        rects.append((name, _corners((-hx_o - g, hx_o + g, -hy_o - g, hy_o + g), poses[name])))
        if poses[name][0] < TABLE_CENTRE[0] - hx + 0.1:
            raise InvalidInput(f"{name} at ({poses[name][0]:.3f}, {poses[name][1]:.3f}) overlaps the arm's base")
    for name, c in rects:
        if not (np.all(c[:, 0] >= TABLE_CENTRE[0] - hx) and np.all(c[:, 0] <= TABLE_CENTRE[0] + hx)
                and np.all(np.abs(c[:, 1] - TABLE_CENTRE[1]) <= hy)):
            x, y = poses[name][:2]
            raise InvalidInput(f"{name} at ({x:.3f}, {y:.3f}) is off the table")
    for i, (a, ca) in enumerate(rects):
        for b, cb in rects[i + 1:]:
            if _rectangles_overlap(ca, cb, 0.01):
                raise InvalidInput(f"{a} at ({poses[a][0]:.3f}, {poses[a][1]:.3f}) overlaps {b} at ({poses[b][0]:.3f}, {poses[b][1]:.3f})")


def _parse_fragment(text: str, what: str) -> ET.Element:
    try:
        return ET.fromstring(text)
    except ET.ParseError as err:
        raise InvalidInput(f"{what}: not well-formed MJCF: {err}") from err


__all__ = [
    "TCP_OFFSET", "FINGERTIP_OFFSET", "FINGER_STROKE", "KEY_PRESSED_FRACTION", "CONTAINER_WALL",
    "ArmChain", "CameraInfo", "World", "build_world", "chain_from_arm", "default_chain", "look_at", "merge_appliance",
    "appliance_radius", "appliance_footprint", "nominal_placements", "sample_placements", "part_sites_local", "reach_fault",
    "REACH_BAND", "DISTRACTOR_GAP", "wrist_limits",
]
