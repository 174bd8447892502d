"""The task-folder format: a household task as data, never as code.

A task folder holds everything needed to set a task up and to check it, and nothing that runs:

```
my-task/
  task.json          what is where, what the parts are, what the appliance does, what success is
  manual.txt         the appliance's instruction text (plain text or Markdown)
  appliance.xml      one MuJoCo MJCF model per appliance (bodies, joints, sites; angles in radians:
                     <compiler angle="radian"/>; no <include>). The robot reads it too
                     (manualbot.mjcf): box, sphere, capsule, cylinder, ellipsoid and mesh geoms,
                     hinge and slide joints, <default> classes and <frame>s
  cup.stl ...        meshes of loose objects (optional; shapes can be declared instead)
```

``task.json`` (format ``manualbot.task/1``; metres, degrees, seconds, millilitres)::

    {
      "format": "manualbot.task/1",
      "name": "dispensing-water",
      "description": "...",
      "manual": "manual.txt",
      "appliances": {
        "thermos_pot": {"model": "thermos_pot.xml", "xy": [0.81, 0.36], "yaw_deg": 0,
                         "random": {"xy_m": 0.0, "yaw_deg": 0.0}, "words": ["pot", "thermos"]}
      },
      "parts": {
        "push_key": {"appliance": "thermos_pot", "kind": "key", "site": "push_key",
                     "joint": "push_key_slide", "words": ["push key", "push", "dispense key"],
                     "press": {"axis": [1, 0, 0], "depth_m": 0.012, "hold_s": 5.0}},
        "spout": {"appliance": "thermos_pot", "kind": "spout", "site": "spout",
                  "words": ["spout", "nozzle"], "place": {"offset": [0, 0, 0]}},
        "door": {"appliance": "oven", "kind": "door", "site": "door_handle", "joint": "door_hinge",
                 "words": ["door"], "grasp": {"approach": "front", "radius_m": 0.008},
                 "hinge": {"site": "door_hinge_site", "axis": [0, 0, 1], "open_deg": 84}}
      },
      "objects": {
        "cup": {"shape": {"type": "cylinder", "radius_m": 0.035, "height_m": 0.09},
                "rgba": [0.92, 0.92, 0.95, 1], "mass_kg": 0.12, "words": ["cup", "mug"],
                "pose": [0.74, -0.02, 0], "random": {"xy_m": 0.10, "yaw_deg": 180},
                "container": {"capacity_ml": 200}, "grasp": {"approach": "top", "height_m": 0.055}}
      },
      "distractors": {
        "blue_cup": {"like": "cup", "rgba": [0.2, 0.35, 0.85, 1], "pose": [0.64, 0.14, 0], "random": {"xy_m": 0.04}},
        "white_box": {"shape": {"type": "box", "size_m": [0.16, 0.07, 0.06]}, "rgba": [0.92, 0.92, 0.95, 1],
                      "pose": [0.62, -0.24, 0], "random": {"xy_m": 0.04, "yaw_deg": 180}}
      },
      "behaviour": {
        "states": {"locked": true, "latched": true},
        "on_press": [{"part": "lock_key", "toggle": "locked"}, {"part": "release", "set": {"latched": false}}],
        "latches": [{"part": "door", "equality": "door_latch", "state": "latched", "pop_velocity": 1.2}],
        "flows": [{"from": "spout", "rate_ml_s": 30, "when": {"states": {"locked": false},
                   "held": ["push_key"]}}]
      },
      "checks": {
        "cup_under_spout": {"type": "horizontal_distance", "object": "cup", "part": "spout", "max_m": 0.01},
        "cup_upright": {"type": "upright", "object": "cup", "max_deg": 10},
        "push_key_pressed": {"type": "presses", "part": "push_key", "min": 1},
        "unlocked": {"type": "state", "state": "locked", "equals": false},
        "water_in_cup": {"type": "volume", "object": "cup", "min_ml": 50},
        "door_opened": {"type": "joint_angle", "part": "door", "min_deg": 80}
      },
      "demonstration": [{"do": "pick", "object": "cup"}, {"do": "place", "object": "cup", "at": "spout"},
                        {"do": "press", "part": "push_key"}, {"do": "open", "part": "door", "angle_deg": 30}],
      "scene": {"camera": {"eye": [0.45, -0.05, 1.25], "target": [0.8, -0.05, 0]},
                "clutter_regions": [[[0.96, 1.2], [-0.3, 0.22]]]}
    }

Part kinds: ``key`` (spring key; pressed along ``press.axis``, given in the part site's frame),
``button`` (the same for a push button), ``dial``, ``door``, ``lid``, ``lever`` (hinged: grasped at
the part's site, turned about ``hinge``), ``spout``, ``container``, ``area`` (places an object is
put: ``place``), ``slot`` (a held object goes in straight down: ``insert.depth_m``). A ``lever``
with ``press`` and no ``hinge`` is pushed along its slide (a switch pushed down). A
``container`` part may declare ``fill`` (``capacity_ml``, the opening's ``radius_m``, ``through``:
the lid that must be open); a container object may hold ``initial_ml`` to pour. ``behaviour.timers``
end programs (``{"state": "heating", "after_s": 3, "set": {"heating": false}}``); ``skips`` name
manual steps the robot is not meant to do, with the reason (``{"words": ["plug"], "reason": ...}``).
A ``demonstration`` step ``place`` without ``at`` sets the object back where it was picked up.
``words`` are what a manual may call the thing; grounding matches plan targets against them.
``distractors`` are look-alikes the world puts on the table (never named by the manual, never to be
touched): ``like`` copies an object's shape, colour and mass, ``shape``/``rgba``/``mass_kg``
override them; each must differ from every object in colour (RGB distance >= 0.4, components
0..1, after scaling to the same brightness: a darker shade counts as the same colour) or be larger:
its longest side (of its bounding box) >= 4 cm longer than the object's — the robot rejects a
cluster reaching beyond the object's model in any pose; a smaller look-alike it could not tell
from the object partly hidden.

Which side reads what: the robot is given the manual, the appliance models (the CAD) with their
part declarations, the objects' models (shape, size, colour, words) and where on the table to
look (each appliance's region: its nominal placement and its ``random`` range). ``behaviour``,
``checks``, ``demonstration``, ``distractors``, the objects' randomisation and the true poses are
the world's: only the simulator, the demonstrator and the verifier read them.

Loading never runs code from the folder: JSON is parsed, models are parsed as XML and checked
(no ``<include>``, mesh files must lie inside the folder). Every fault is a
:class:`~manualbot.errors.TaskFormatError` naming the file and the field.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from manualbot.errors import InvalidInput, TaskFormatError
from manualbot.mjcf import MjcfModel

FORMAT = "manualbot.task/1"
PART_KINDS: tuple[str, ...] = ("key", "button", "dial", "door", "lid", "lever", "spout", "container", "area", "slot")
PRESSABLE: frozenset[str] = frozenset({"key", "button"})
HINGED: frozenset[str] = frozenset({"door", "lid", "lever", "dial"})
CHECK_TYPES: tuple[str, ...] = ("horizontal_distance", "upright", "presses", "state", "volume", "joint_angle", "inside")
DEMO_ACTIONS: tuple[str, ...] = ("pick", "place", "press", "open", "close", "insert", "pour", "lift", "lower", "hold")
SHAPES: tuple[str, ...] = ("cylinder", "box", "mesh")
MAX_TASK_JSON_BYTES = 1 << 20  # a task description is a page of JSON, not megabytes
MAX_MODEL_BYTES = 8 << 20
MAX_MANUAL_BYTES = 1 << 20
MAX_ITEMS = 256  # parts, objects, checks, demonstration steps per task
DISTRACTOR_MIN_COLOUR = 0.4  # RGB distance (0..1) a same-shaped distractor must keep from an object's colour
DISTRACTOR_MIN_GROWTH = 0.04  # m a same-coloured distractor's longest side must exceed an object's
_FORBIDDEN_MJCF = frozenset({"include", "plugin", "extension"})


# ---- the data model --------------------------------------------------------------------------


@dataclass(frozen=True)
class Placement:
    """Where a thing stands: nominal ``xy`` (m) and ``yaw`` (rad) in the world (table) frame, and
    the uniform randomisation around it (``xy_range`` m in x and y, ``yaw_range`` rad)."""

    xy: tuple[float, float]
    yaw: float = 0.0
    xy_range: float = 0.0
    yaw_range: float = 0.0


@dataclass(frozen=True)
class ApplianceSpec:
    """An appliance: its MJCF model (the CAD the robot is given) and where it stands."""

    name: str
    model_path: Path
    model_xml: str
    placement: Placement
    words: tuple[str, ...] = ()


@dataclass(frozen=True)
class PressSpec:
    """How a key is pressed: ``axis`` (unit, in the part site's frame) into the key, how far
    past its face (m) and how long it is held down (s)."""

    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    depth: float = 0.012
    hold: float = 0.3


@dataclass(frozen=True)
class GraspSpec:
    """How a thing is grasped: ``approach`` ``"top"`` (fingers straddle it from above),
    ``"side"`` (horizontally, radially from the robot) or ``"front"`` (along the part site's
    -x axis, i.e. towards the face the site looks out of); ``radius`` of what the fingers close
    on (m); ``height`` of the grasp point above the object's base (m, objects)."""

    approach: str = "top"
    radius: float = 0.01
    height: float | None = None


@dataclass(frozen=True)
class HingeSpec:
    """A hinged part's axis: the site on the axis, the axis (unit, in that site's frame) and how
    far the task opens it (rad)."""

    site: str
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    open_angle: float = math.radians(84.0)


@dataclass(frozen=True)
class PlaceSpec:
    """Where a carried object is set down relative to the part site (m, world-aligned offset of
    the object's axis from the site, in x and y). The object stands on the table below the site
    (a spout), or with ``surface`` on the site's own height (a turntable, a shelf: the site marks
    the surface). The hand comes the last ``approach`` metres horizontally (far enough to start
    outside an enclosure the surface is in)."""

    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    surface: bool = False
    approach: float = 0.08


@dataclass(frozen=True)
class InsertSpec:
    """A slot: a held object goes in straight down (along world -z) until its base is ``depth``
    below the slot's site (the opening's centre, m), is let go there and rests on the slot's floor."""

    depth: float = 0.03


@dataclass(frozen=True)
class FillSpec:
    """A fixed container's opening (at the part's site): liquid falling within ``radius`` (m) of
    the site's vertical line goes in, up to ``capacity_ml``."""

    capacity_ml: float
    radius: float
    through: str | None = None  # a hinged part (a lid) that must be open for liquid to get in


@dataclass(frozen=True)
class PartSpec:
    """A named, typed part of an appliance (see module doc)."""

    name: str
    appliance: str
    kind: str
    site: str
    words: tuple[str, ...]
    joint: str | None = None
    press: PressSpec | None = None
    grasp: GraspSpec | None = None
    hinge: HingeSpec | None = None
    place: PlaceSpec | None = None
    insert: InsertSpec | None = None
    fill: FillSpec | None = None

    @property
    def pressable(self) -> bool:
        """A key, a button, or a lever that is pressed (it declares ``press`` instead of a hinge)."""
        return self.press is not None and self.joint is not None


@dataclass(frozen=True)
class ShapeSpec:
    """A loose object's shape: ``cylinder`` (radius, height), ``box`` (size = full x, y, z) or
    ``mesh`` (a file in the folder; ``size`` its bounding box after scaling)."""

    type: str
    radius: float = 0.0
    height: float = 0.0
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mesh: Path | None = None
    scale: float = 1.0


@dataclass(frozen=True)
class ObjectSpec:
    """A loose object: shape, colour, mass, the words for it, where it stands."""

    name: str
    shape: ShapeSpec
    rgba: tuple[float, float, float, float]
    mass: float
    words: tuple[str, ...]
    placement: Placement
    grasp: GraspSpec
    capacity_ml: float | None = None  # a container: holds up to this volume
    initial_ml: float = 0.0  # liquid in it at the start (a jug to pour from)

    @property
    def height(self) -> float:
        return self.shape.height if self.shape.type == "cylinder" else self.shape.size[2]

    @property
    def radius(self) -> float:
        """Half the smaller horizontal extent (what the fingers close across), m."""
        return self.shape.radius if self.shape.type == "cylinder" else 0.5 * min(self.shape.size[:2])


@dataclass(frozen=True)
class Condition:
    """All must hold: every ``states`` entry equals its value, every part in ``held`` is down."""

    states: dict[str, bool] = field(default_factory=dict)
    held: tuple[str, ...] = ()


@dataclass(frozen=True)
class PressEvent:
    """On a new press of ``part``: ``toggle`` a state and/or ``set`` states."""

    part: str
    toggle: str | None = None
    set: dict[str, bool] = field(default_factory=dict)


@dataclass(frozen=True)
class Latch:
    """A part held by the MJCF equality ``equality`` while state ``state`` is true; when it
    becomes false the equality is switched off and the part's joint gets ``pop_velocity``. With
    ``catch_deg`` the latch catches again (the state turns true) when the part's joint comes back
    within that many degrees (or, for a slide, millimetres) of zero: a cover shut until it clicks."""

    part: str
    equality: str
    state: str
    pop_velocity: float = 0.0
    catch_deg: float | None = None


@dataclass(frozen=True)
class Flow:
    """Liquid from a spout part at ``rate_ml_s`` while ``when`` holds; it goes into the container
    object whose opening is under the spout, else it is spilled."""

    source: str
    rate_ml_s: float
    when: Condition


@dataclass(frozen=True)
class Timer:
    """When ``state`` has been true for ``after_s`` seconds, ``set`` states (a program ends, a
    switch pops up)."""

    state: str
    after_s: float
    set: dict[str, bool] = field(default_factory=dict)


@dataclass(frozen=True)
class Behaviour:
    """What the appliance does (world side): states, press events, latches, flows, timers."""

    states: dict[str, bool] = field(default_factory=dict)
    on_press: tuple[PressEvent, ...] = ()
    latches: tuple[Latch, ...] = ()
    flows: tuple[Flow, ...] = ()
    timers: tuple[Timer, ...] = ()


@dataclass(frozen=True)
class RobotSkip:
    """A manual step the robot is not meant to do (something out of the arm's reach): plan
    targets matching ``words`` are skipped with ``reason`` in the run's record."""

    words: tuple[str, ...]
    reason: str


@dataclass(frozen=True)
class CheckSpec:
    """One success predicate over the world state (see :data:`CHECK_TYPES`)."""

    name: str
    type: str
    params: dict[str, Any]


@dataclass(frozen=True)
class DemoStep:
    """One action of the demonstrator's script (world side)."""

    do: str
    target: str
    at: str | None = None
    angle: float = math.radians(30.0)
    seconds: float = 3.0  # pour: how long the vessel is held tilted


@dataclass(frozen=True)
class SceneSpec:
    """Camera placement (eye and target, world frame, m) and the regions clutter may stand in."""

    camera_eye: tuple[float, float, float] = (0.45, -0.05, 1.25)
    camera_target: tuple[float, float, float] = (0.80, -0.05, 0.0)
    clutter_regions: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = ()


@dataclass(frozen=True)
class TaskSpec:
    """A loaded, validated task folder."""

    name: str
    folder: Path
    description: str
    manual: str
    appliances: dict[str, ApplianceSpec]
    parts: dict[str, PartSpec]
    objects: dict[str, ObjectSpec]
    behaviour: Behaviour
    checks: dict[str, CheckSpec]
    demonstration: tuple[DemoStep, ...]
    scene: SceneSpec
    skips: tuple[RobotSkip, ...] = ()
    distractors: dict[str, ObjectSpec] = field(default_factory=dict)  # world side: look-alikes on the table


# ---- loading -----------------------------------------------------------------------------------


class _Reader:
    """Typed field access that names the file and the field in every error."""

    def __init__(self, file: Path) -> None:
        self.file = file

    def fail(self, where: str, msg: str) -> TaskFormatError:
        return TaskFormatError(f"{self.file}: {where}: {msg}")

    def obj(self, d: Any, where: str) -> dict[str, Any]:
        if not isinstance(d, dict):
            raise self.fail(where, f"must be an object, got {type(d).__name__}")
        if len(d) > MAX_ITEMS:
            raise self.fail(where, f"has {len(d)} entries, more than the limit {MAX_ITEMS}")
        return d

    def keys(self, d: dict[str, Any], where: str, allowed: set[str], required: set[str] = frozenset()) -> None:  # type: ignore[assignment]
        unknown = sorted(set(d) - allowed)
        if unknown:
            raise self.fail(where, f"unknown field(s) {unknown}; allowed: {sorted(allowed)}")
        missing = sorted(required - set(d))
        if missing:
            raise self.fail(where, f"missing field(s) {missing}")

    def num(self, d: dict[str, Any], key: str, where: str, default: float | None = None, lo: float = -math.inf,
            hi: float = math.inf) -> float:
        if key not in d:
            if default is None:
                raise self.fail(f"{where}.{key}", "missing")
            return default
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.fail(f"{where}.{key}", f"must be a finite number, got {v!r}")
        if not lo <= v <= hi:
            raise self.fail(f"{where}.{key}", f"{v} is outside [{lo}, {hi}]")
        return float(v)

    def vec(self, d: dict[str, Any], key: str, where: str, n: int, default: tuple[float, ...] | None = None) -> tuple[float, ...]:
        if key not in d:
            if default is None:
                raise self.fail(f"{where}.{key}", "missing")
            return default
        v = d[key]
        if not isinstance(v, list) or len(v) != n or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v):
            raise self.fail(f"{where}.{key}", f"must be a list of {n} finite numbers, got {v!r}")
        return tuple(float(x) for x in v)

    def text(self, d: dict[str, Any], key: str, where: str, default: str | None = None) -> str:
        if key not in d:
            if default is None:
                raise self.fail(f"{where}.{key}", "missing")
            return default
        v = d[key]
        if not isinstance(v, str) or not v.strip() or len(v) > 10_000:
            raise self.fail(f"{where}.{key}", f"must be a non-empty string, got {v!r}")
        return v

    def words(self, d: dict[str, Any], where: str) -> tuple[str, ...]:
        v = d.get("words", [])
        if not isinstance(v, list) or not all(isinstance(w, str) and w.strip() for w in v) or len(v) > MAX_ITEMS:
            raise self.fail(f"{where}.words", f"must be a list of non-empty strings, got {v!r}")
        return tuple(w.strip() for w in v)

    def flag_map(self, d: Any, where: str) -> dict[str, bool]:
        d = self.obj(d, where)
        for k, v in d.items():
            if not isinstance(v, bool):
                raise self.fail(f"{where}.{k}", f"must be true or false, got {v!r}")
        return dict(d)

    def unit(self, v: tuple[float, ...], where: str) -> tuple[float, float, float]:
        n = math.sqrt(sum(x * x for x in v))
        if n < 1e-9:
            raise self.fail(where, "must not be the zero vector")
        return (v[0] / n, v[1] / n, v[2] / n)


def _safe_file(folder: Path, rel: str, r: _Reader, where: str, limit: int) -> Path:
    """``rel`` resolved inside ``folder`` (no escaping by ``..`` or links), existing, bounded."""
    p = (folder / rel).resolve()
    root = folder.resolve()
    if root not in p.parents:
        raise r.fail(where, f"{rel!r} lies outside the task folder")
    if not p.is_file():
        raise r.fail(where, f"{rel!r} does not exist in {folder}")
    if p.stat().st_size > limit:
        raise r.fail(where, f"{rel!r} is {p.stat().st_size} bytes, more than the limit {limit}")
    return p


def _placement(r: _Reader, d: dict[str, Any], where: str, xy_key: str = "xy") -> Placement:
    if xy_key == "pose":
        x, y, yaw_deg = r.vec(d, "pose", where, 3)
        xy: tuple[float, float] = (x, y)
    else:
        xy = r.vec(d, "xy", where, 2)  # type: ignore[assignment]
        yaw_deg = r.num(d, "yaw_deg", where, 0.0, -360.0, 360.0)
    rnd = r.obj(d.get("random", {}), f"{where}.random")
    r.keys(rnd, f"{where}.random", {"xy_m", "yaw_deg"})
    return Placement(xy, math.radians(yaw_deg), r.num(rnd, "xy_m", f"{where}.random", 0.0, 0.0, 0.5),
                     math.radians(r.num(rnd, "yaw_deg", f"{where}.random", 0.0, 0.0, 180.0)))


def _model(r: _Reader, folder: Path, rel: str, where: str) -> tuple[Path, str, ET.Element]:
    path = _safe_file(folder, rel, r, where, MAX_MODEL_BYTES)
    text = path.read_text(encoding="utf-8", errors="strict")
    if "<!DOCTYPE" in text or "<!ENTITY" in text:
        raise r.fail(where, f"{rel}: DTDs and entities are not allowed in a model")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as err:
        raise TaskFormatError(f"{path}: not well-formed XML: {err}") from err
    if root.tag != "mujoco":
        raise TaskFormatError(f"{path}: the root element must be <mujoco>, got <{root.tag}>")
    for el in root.iter():
        if el.tag in _FORBIDDEN_MJCF:
            raise TaskFormatError(f"{path}: <{el.tag}> is not allowed in a task folder's model")
        f = el.get("file")
        if f is not None:
            _safe_file(folder, f, _Reader(path), f"<{el.tag} file=...>", MAX_MODEL_BYTES)
    comp = root.find("compiler")
    if comp is None or comp.get("angle") != "radian":
        raise TaskFormatError(f"{path}: declare <compiler angle=\"radian\"/> (the scene is compiled in radians; "
                              "MuJoCo's default is degrees)")
    bodies = root.findall("worldbody/body")
    if len(bodies) != 1:
        raise TaskFormatError(f"{path}: <worldbody> must hold exactly one top-level <body> (the appliance), found {len(bodies)}")
    MjcfModel.read(text, path.parent, str(path))  # the robot must be able to read what the simulator builds
    return path, text, root


def _names(root: ET.Element, tag: str) -> set[str]:
    return {el.get("name", "") for el in root.iter(tag)} - {""}


def _press(r: _Reader, d: Any, where: str) -> PressSpec:
    d = r.obj(d, where)
    r.keys(d, where, {"axis", "depth_m", "hold_s"})
    return PressSpec(r.unit(r.vec(d, "axis", where, 3, (1.0, 0.0, 0.0)), f"{where}.axis"),
                     r.num(d, "depth_m", where, 0.012, 0.0, 0.05), r.num(d, "hold_s", where, 0.3, 0.0, 60.0))


def _grasp(r: _Reader, d: Any, where: str, default_radius: float | None = None) -> GraspSpec:
    d = r.obj(d, where)
    r.keys(d, where, {"approach", "radius_m", "height_m"})
    approach = r.text(d, "approach", where, "top")
    if approach not in ("top", "side", "front"):
        raise r.fail(f"{where}.approach", f"must be 'top', 'side' or 'front', got {approach!r}")
    radius = r.num(d, "radius_m", where, default_radius, 0.001, 0.06)
    height = r.num(d, "height_m", where, -1.0, 0.0, 1.0) if "height_m" in d else None
    return GraspSpec(approach, radius, height)


def _part(r: _Reader, name: str, d: Any, appliances: dict[str, ApplianceSpec], models: dict[str, ET.Element]) -> PartSpec:
    where = f"parts.{name}"
    d = r.obj(d, where)
    r.keys(d, where, {"appliance", "kind", "site", "joint", "words", "press", "grasp", "hinge", "place", "insert", "fill"},
           {"kind", "site"})
    app = r.text(d, "appliance", where, next(iter(appliances)) if len(appliances) == 1 else None)
    if app not in appliances:
        raise r.fail(f"{where}.appliance", f"unknown appliance {app!r}; known: {sorted(appliances)}")
    kind = r.text(d, "kind", where)
    if kind not in PART_KINDS:
        raise r.fail(f"{where}.kind", f"unknown kind {kind!r}; known: {list(PART_KINDS)}")
    model = models[app]
    site = r.text(d, "site", where)
    if site not in _names(model, "site"):
        raise r.fail(f"{where}.site", f"no site {site!r} in {appliances[app].model_path.name}")
    joint = None
    if "joint" in d:
        joint = r.text(d, "joint", where)
        if joint not in _names(model, "joint"):
            raise r.fail(f"{where}.joint", f"no joint {joint!r} in {appliances[app].model_path.name}")
    press = _press(r, d["press"], f"{where}.press") if "press" in d else (PressSpec() if kind in PRESSABLE else None)
    grasp = _grasp(r, d["grasp"], f"{where}.grasp") if "grasp" in d else None
    hinge = None
    if "hinge" in d:
        h = r.obj(d["hinge"], f"{where}.hinge")
        r.keys(h, f"{where}.hinge", {"site", "axis", "open_deg"}, {"site"})
        hs = r.text(h, "site", f"{where}.hinge")
        if hs not in _names(model, "site"):
            raise r.fail(f"{where}.hinge.site", f"no site {hs!r} in {appliances[app].model_path.name}")
        hinge = HingeSpec(hs, r.unit(r.vec(h, "axis", f"{where}.hinge", 3, (0.0, 0.0, 1.0)), f"{where}.hinge.axis"),
                          math.radians(r.num(h, "open_deg", f"{where}.hinge", 84.0, 1.0, 180.0)))
    pressed_lever = kind == "lever" and "press" in d and hinge is None  # a lever pushed down along its slide
    if pressed_lever and joint is None:
        raise r.fail(where, "a pressed lever needs 'joint' (its slide)")
    if kind in HINGED and kind != "dial" and not pressed_lever and (hinge is None or grasp is None or joint is None):
        raise r.fail(where, f"a {kind} needs 'joint', 'grasp' and 'hinge' (or, for a lever pushed down, 'joint' and 'press')")
    place = None
    if "place" in d:
        p = r.obj(d["place"], f"{where}.place")
        r.keys(p, f"{where}.place", {"offset", "surface", "approach_m"})
        surface = p.get("surface", False)
        if not isinstance(surface, bool):
            raise r.fail(f"{where}.place.surface", f"must be true or false, got {surface!r}")
        place = PlaceSpec(r.vec(p, "offset", f"{where}.place", 3, (0.0, 0.0, 0.0)), surface,  # type: ignore[arg-type]
                          r.num(p, "approach_m", f"{where}.place", 0.08, 0.0, 0.5))
    elif kind in ("spout", "area", "container"):
        place = PlaceSpec()
    insert = None
    if "insert" in d or kind == "slot":
        if kind != "slot":
            raise r.fail(f"{where}.insert", f"only a slot takes 'insert', not a {kind}")
        x = r.obj(d.get("insert", {}), f"{where}.insert")
        r.keys(x, f"{where}.insert", {"depth_m"})
        insert = InsertSpec(r.num(x, "depth_m", f"{where}.insert", 0.03, 0.0, 0.3))
    fill = None
    if "fill" in d:
        if kind != "container":
            raise r.fail(f"{where}.fill", f"only a container part takes 'fill', not a {kind}")
        x = r.obj(d["fill"], f"{where}.fill")
        r.keys(x, f"{where}.fill", {"capacity_ml", "radius_m", "through"}, {"capacity_ml", "radius_m"})
        fill = FillSpec(r.num(x, "capacity_ml", f"{where}.fill", None, 1.0, 1e5), r.num(x, "radius_m", f"{where}.fill", None, 0.005, 0.3),
                        r.text(x, "through", f"{where}.fill") if "through" in x else None)
    return PartSpec(name, app, kind, site, r.words(d, where) or (name.replace("_", " "),), joint, press, grasp, hinge, place,
                    insert, fill)


def _shape(r: _Reader, folder: Path, d: Any, where: str) -> ShapeSpec:
    d = r.obj(d, where)
    r.keys(d, where, {"type", "radius_m", "height_m", "size_m", "file", "scale"}, {"type"})
    t = r.text(d, "type", where)
    if t == "cylinder":
        return ShapeSpec(t, radius=r.num(d, "radius_m", where, None, 0.005, 0.3), height=r.num(d, "height_m", where, None, 0.005, 0.6))
    if t == "box":
        size = r.vec(d, "size_m", where, 3)
        if not all(0.005 <= s <= 0.6 for s in size):
            raise r.fail(f"{where}.size_m", f"every side must be in [0.005, 0.6] m, got {size}")
        return ShapeSpec(t, size=size)  # type: ignore[arg-type]
    if t == "mesh":
        rel = r.text(d, "file", where)
        path = _safe_file(folder, rel, r, f"{where}.file", MAX_MODEL_BYTES)
        size = r.vec(d, "size_m", where, 3)
        return ShapeSpec(t, size=size, mesh=path, scale=r.num(d, "scale", where, 1.0, 1e-4, 1e4), height=size[2])  # type: ignore[arg-type]
    raise r.fail(f"{where}.type", f"unknown shape {t!r}; known: {list(SHAPES)}")


def _object(r: _Reader, folder: Path, name: str, d: Any) -> ObjectSpec:
    where = f"objects.{name}"
    d = r.obj(d, where)
    r.keys(d, where, {"shape", "rgba", "mass_kg", "words", "pose", "random", "container", "grasp"}, {"shape", "pose"})
    shape = _shape(r, folder, d["shape"], f"{where}.shape")
    rgba = r.vec(d, "rgba", where, 4, (0.8, 0.8, 0.8, 1.0))
    if not all(0.0 <= c <= 1.0 for c in rgba):
        raise r.fail(f"{where}.rgba", f"components must be in [0, 1], got {rgba}")
    cap, initial = None, 0.0
    if "container" in d:
        c = r.obj(d["container"], f"{where}.container")
        r.keys(c, f"{where}.container", {"capacity_ml", "initial_ml"}, {"capacity_ml"})
        cap = r.num(c, "capacity_ml", f"{where}.container", None, 1.0, 1e5)
        initial = r.num(c, "initial_ml", f"{where}.container", 0.0, 0.0, cap)
    radius = shape.radius if shape.type == "cylinder" else 0.5 * min(shape.size[:2])
    grasp = _grasp(r, d.get("grasp", {}), f"{where}.grasp", default_radius=radius)
    return ObjectSpec(name, shape, rgba, r.num(d, "mass_kg", where, 0.15, 0.001, 5.0),  # type: ignore[arg-type]
                      r.words(d, where) or (name.replace("_", " "),), _placement(r, d, where, "pose"), grasp, cap, initial)


def _condition(r: _Reader, d: Any, where: str, parts: dict[str, PartSpec], states: dict[str, bool]) -> Condition:
    d = r.obj(d, where)
    r.keys(d, where, {"states", "held"})
    st = r.flag_map(d.get("states", {}), f"{where}.states")
    for k in st:
        if k not in states:
            raise r.fail(f"{where}.states.{k}", f"unknown state; declared: {sorted(states)}")
    held = d.get("held", [])
    if not isinstance(held, list) or not all(isinstance(h, str) for h in held):
        raise r.fail(f"{where}.held", f"must be a list of part names, got {held!r}")
    for h in held:
        if h not in parts or not parts[h].pressable:
            raise r.fail(f"{where}.held", f"{h!r} is not a key, button or pressed lever part")
    return Condition(st, tuple(held))


def _behaviour(r: _Reader, d: Any, parts: dict[str, PartSpec], models: dict[str, ET.Element]) -> Behaviour:
    d = r.obj(d, "behaviour")
    r.keys(d, "behaviour", {"states", "on_press", "latches", "flows", "timers"})
    states = r.flag_map(d.get("states", {}), "behaviour.states")

    def items(key: str) -> list[tuple[str, dict[str, Any]]]:
        v = d.get(key, [])
        if not isinstance(v, list) or len(v) > MAX_ITEMS:
            raise r.fail(f"behaviour.{key}", "must be a list")
        return [(f"behaviour.{key}[{i}]", r.obj(x, f"behaviour.{key}[{i}]")) for i, x in enumerate(v)]

    def part_of(x: dict[str, Any], where: str, key: str = "part") -> str:
        p = r.text(x, key, where)
        if p not in parts:
            raise r.fail(f"{where}.{key}", f"unknown part {p!r}; known: {sorted(parts)}")
        return p

    def state_of(name: str, where: str) -> str:
        if name not in states:
            raise r.fail(where, f"unknown state {name!r}; declared in behaviour.states: {sorted(states)}")
        return name

    events = []
    for where, x in items("on_press"):
        r.keys(x, where, {"part", "toggle", "set"}, {"part"})
        p = part_of(x, where)
        if parts[p].joint is None:
            raise r.fail(f"{where}.part", f"{p!r} has no joint, so it cannot be pressed")
        tog = state_of(r.text(x, "toggle", where), f"{where}.toggle") if "toggle" in x else None
        st = r.flag_map(x.get("set", {}), f"{where}.set")
        for k in st:
            state_of(k, f"{where}.set.{k}")
        events.append(PressEvent(p, tog, st))
    latches = []
    for where, x in items("latches"):
        r.keys(x, where, {"part", "equality", "state", "pop_velocity", "catch_deg"}, {"part", "equality", "state"})
        p = part_of(x, where)
        eqs = {el.get("name", "") for sec in models[parts[p].appliance].iter("equality") for el in sec}
        eq = r.text(x, "equality", where)
        if eq not in eqs:
            raise r.fail(f"{where}.equality", f"no equality constraint {eq!r} in the appliance model")
        catch = r.num(x, "catch_deg", where, None, 0.1, 45.0) if "catch_deg" in x else None
        latches.append(Latch(p, eq, state_of(r.text(x, "state", where), f"{where}.state"), r.num(x, "pop_velocity", where, 0.0, -20.0, 20.0),
                             catch))
    flows = []
    for where, x in items("flows"):
        r.keys(x, where, {"from", "rate_ml_s", "when"}, {"from", "rate_ml_s"})
        src = part_of(x, where, "from")
        flows.append(Flow(src, r.num(x, "rate_ml_s", where, None, 0.0, 1e4), _condition(r, x.get("when", {}), f"{where}.when", parts, states)))
    timers = []
    for where, x in items("timers"):
        r.keys(x, where, {"state", "after_s", "set"}, {"state", "after_s", "set"})
        st = r.flag_map(x["set"], f"{where}.set")
        for k in st:
            state_of(k, f"{where}.set.{k}")
        timers.append(Timer(state_of(r.text(x, "state", where), f"{where}.state"), r.num(x, "after_s", where, None, 0.0, 3600.0), st))
    return Behaviour(states, tuple(events), tuple(latches), tuple(flows), tuple(timers))


_CHECK_FIELDS: dict[str, tuple[set[str], set[str]]] = {
    "horizontal_distance": ({"object", "part", "max_m"}, {"object", "part", "max_m"}),
    "upright": ({"object", "max_deg"}, {"object", "max_deg"}),
    "presses": ({"part", "min"}, {"part", "min"}),
    "state": ({"state", "equals"}, {"state", "equals"}),
    "volume": ({"object", "part", "min_ml", "max_ml"}, {"min_ml"}),
    "joint_angle": ({"part", "min_deg", "max_deg"}, {"part"}),
    "inside": ({"object", "part", "margin_m", "max_z_m"}, {"object", "part"}),
}


def _checks(r: _Reader, d: Any, parts: dict[str, PartSpec], objects: dict[str, ObjectSpec], states: dict[str, bool]) -> dict[str, CheckSpec]:
    d = r.obj(d, "checks")
    if not d:
        raise r.fail("checks", "a task needs at least one success check")
    out = {}
    for name, c in d.items():
        where = f"checks.{name}"
        c = r.obj(c, where)
        t = r.text(c, "type", where)
        if t not in _CHECK_FIELDS:
            raise r.fail(f"{where}.type", f"unknown predicate {t!r}; known: {list(CHECK_TYPES)}")
        allowed, required = _CHECK_FIELDS[t]
        r.keys(c, where, allowed | {"type"}, required | {"type"})
        params = {k: v for k, v in c.items() if k != "type"}
        if "object" in params and params["object"] not in objects:
            raise r.fail(f"{where}.object", f"unknown object {params['object']!r}; known: {sorted(objects)}")
        if "part" in params and params["part"] not in parts:
            raise r.fail(f"{where}.part", f"unknown part {params['part']!r}; known: {sorted(parts)}")
        if "state" in params and params["state"] not in states:
            raise r.fail(f"{where}.state", f"unknown state {params['state']!r}; declared: {sorted(states)}")
        for k in ("max_m", "max_deg", "min", "min_ml", "max_ml", "min_deg", "margin_m", "max_z_m"):
            if k in params:
                r.num(params, k, where)
        if t == "state" and not isinstance(params["equals"], bool):
            raise r.fail(f"{where}.equals", "must be true or false")
        if t == "joint_angle" and parts[params["part"]].joint is None:
            raise r.fail(f"{where}.part", f"{params['part']!r} has no joint")
        if t == "volume" and ("object" in params) == ("part" in params):
            raise r.fail(where, "a volume check names exactly one of 'object' (a container object) and 'part' (a container part)")
        if t == "volume" and "object" in params and objects[params["object"]].capacity_ml is None:
            raise r.fail(f"{where}.object", f"{params['object']!r} is not a container")
        if t == "volume" and "part" in params and parts[params["part"]].fill is None:
            raise r.fail(f"{where}.part", f"{params['part']!r} declares no 'fill' (it holds no liquid)")
        out[name] = CheckSpec(name, t, params)
    return out


def _demo(r: _Reader, d: Any, parts: dict[str, PartSpec], objects: dict[str, ObjectSpec]) -> tuple[DemoStep, ...]:
    if not isinstance(d, list) or not d or len(d) > MAX_ITEMS:
        raise r.fail("demonstration", "must be a non-empty list of steps")
    out = []
    picked: set[str] = set()
    for i, x in enumerate(d):
        where = f"demonstration[{i}]"
        x = r.obj(x, where)
        r.keys(x, where, {"do", "object", "part", "at", "angle_deg", "seconds_s"}, {"do"})
        do = r.text(x, "do", where)
        if do not in DEMO_ACTIONS:
            raise r.fail(f"{where}.do", f"unknown action {do!r}; known: {list(DEMO_ACTIONS)}")
        if do in ("pick", "place", "insert", "pour"):
            target = r.text(x, "object", where)
            if target not in objects:
                raise r.fail(f"{where}.object", f"unknown object {target!r}; known: {sorted(objects)}")
        else:
            target = r.text(x, "part", where)
            if target not in parts:
                raise r.fail(f"{where}.part", f"unknown part {target!r}; known: {sorted(parts)}")
            ok = parts[target].pressable if do in ("press", "hold") else (parts[target].kind in HINGED and parts[target].hinge is not None)
            if not ok:
                raise r.fail(f"{where}.part", f"cannot {do} a {parts[target].kind}")
        at = None
        if do in ("insert", "pour") or (do == "place" and "at" in x):  # a place without 'at': back where it was picked up
            at = r.text(x, "at", where)
            what = {"place": "a part an object can be placed at", "insert": "a slot", "pour": "a container part with 'fill'"}[do]
            spec = parts.get(at)
            fits = spec is not None and {"place": spec.place, "insert": spec.insert, "pour": spec.fill}[do] is not None
            if not fits:
                raise r.fail(f"{where}.at", f"{at!r} is not {what}")
        if do == "place" and at is None and target not in picked:
            raise r.fail(f"{where}.at", f"a place without 'at' sets the {target} back where it was picked up, and no earlier step picks it")
        if do == "pick":
            picked.add(target)
        if do == "pour" and objects[target].initial_ml <= 0.0:
            raise r.fail(f"{where}.object", f"{target!r} holds no liquid to pour (objects.{target}.container.initial_ml)")
        out.append(DemoStep(do, target, at, math.radians(r.num(x, "angle_deg", where, 30.0, 1.0, 180.0)),
                            r.num(x, "seconds_s", where, 3.0, 0.1, 60.0)))
    return tuple(out)


def _scene(r: _Reader, d: Any) -> SceneSpec:
    d = r.obj(d, "scene")
    r.keys(d, "scene", {"camera", "clutter_regions"})
    cam = r.obj(d.get("camera", {}), "scene.camera")
    r.keys(cam, "scene.camera", {"eye", "target"})
    regions = d.get("clutter_regions", [])
    ok = isinstance(regions, list) and len(regions) <= 16 and all(
        isinstance(g, list) and len(g) == 2 and all(isinstance(a, list) and len(a) == 2 and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in a) and a[0] < a[1] for a in g)
        for g in regions)
    if not ok:
        raise r.fail("scene.clutter_regions", "must be a list of [[x0, x1], [y0, y1]] with x0 < x1, y0 < y1")
    d0 = SceneSpec()
    return SceneSpec(r.vec(cam, "eye", "scene.camera", 3, d0.camera_eye), r.vec(cam, "target", "scene.camera", 3, d0.camera_target),  # type: ignore[arg-type]
                     tuple((tuple(map(float, g[0])), tuple(map(float, g[1]))) for g in regions))  # type: ignore[misc]


def load_task(name_or_path: str | Path) -> TaskSpec:
    """Load and validate a task folder (a path) or a shipped task (a name, see :func:`task_names`).

    Raises:
        TaskFormatError: the folder or a file in it is malformed; the message names the file
            and the field.
        InvalidInput: the name is neither a folder nor a shipped task.
    """
    folder = _resolve(name_or_path)
    file = folder / "task.json"
    r = _Reader(file)
    if not file.is_file():
        raise TaskFormatError(f"{folder}: no task.json (a task folder holds task.json, the manual and the models)")
    if file.stat().st_size > MAX_TASK_JSON_BYTES:
        raise TaskFormatError(f"{file}: {file.stat().st_size} bytes, more than the limit {MAX_TASK_JSON_BYTES}")
    try:
        data = json.loads(file.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as err:
        raise TaskFormatError(f"{file}: not valid JSON: {err}") from err
    d = r.obj(data, "top level")
    r.keys(d, "top level", {"format", "name", "description", "manual", "appliances", "parts", "objects", "behaviour",
                            "checks", "demonstration", "scene", "skips", "distractors"}, {"format", "name", "manual", "appliances", "checks"})
    if d["format"] != FORMAT:
        raise r.fail("format", f"must be {FORMAT!r}, got {d['format']!r}")
    name = r.text(d, "name", "top level")
    manual_path = _safe_file(folder, r.text(d, "manual", "top level"), r, "manual", MAX_MANUAL_BYTES)
    try:
        manual = manual_path.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise TaskFormatError(f"{manual_path}: not UTF-8 text: {err}") from err
    if not manual.strip():
        raise TaskFormatError(f"{manual_path}: the manual is empty")
    apps: dict[str, ApplianceSpec] = {}
    models: dict[str, ET.Element] = {}
    app_d = r.obj(d["appliances"], "appliances")
    if not app_d:
        raise r.fail("appliances", "a task needs at least one appliance")
    for an, a in app_d.items():
        where = f"appliances.{an}"
        a = r.obj(a, where)
        r.keys(a, where, {"model", "xy", "yaw_deg", "random", "words"}, {"model", "xy"})
        path, text, root = _model(r, folder, r.text(a, "model", where), f"{where}.model")
        apps[an] = ApplianceSpec(an, path, text, _placement(r, a, where), r.words(a, where))
        models[an] = root
    parts = {pn: _part(r, pn, p, apps, models) for pn, p in r.obj(d.get("parts", {}), "parts").items()}
    for pn, p in parts.items():
        via = p.fill.through if p.fill is not None else None
        if via is not None and (via not in parts or parts[via].hinge is None):
            raise r.fail(f"parts.{pn}.fill.through", f"{via!r} is not a hinged part (a lid or door) of the task")
    objects = {on: _object(r, folder, on, o) for on, o in r.obj(d.get("objects", {}), "objects").items()}
    clash = sorted(set(parts) & set(objects))
    if clash:
        raise r.fail("objects", f"{clash} name both a part and an object")
    distractors = _distractors(r, folder, d.get("distractors", {}), objects, set(parts) | set(apps))
    behaviour = _behaviour(r, d.get("behaviour", {}), parts, models)
    checks = _checks(r, d["checks"], parts, objects, behaviour.states)
    demo = _demo(r, d["demonstration"], parts, objects) if "demonstration" in d else ()
    return TaskSpec(name, folder, str(d.get("description", "")), manual, apps, parts, objects, behaviour, checks, demo,
                    _scene(r, d.get("scene", {})), _skips(r, d.get("skips", [])), distractors)


def _hue_distance(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    """RGB distance (0..1 components) of ``a`` to ``b`` scaled to ``a``'s brightness (within
    0.6-1.8, as lighting changes it): a darker shade of a colour is that colour to a camera."""
    bb = sum(x * x for x in b)
    s = min(max(sum(x * y for x, y in zip(a, b)) / bb, 0.6), 1.8) if bb > 0 else 1.0
    return math.dist(a, [min(max(s * y, 0.0), 1.0) for y in b])


def _longest_side(s: ShapeSpec) -> float:
    """The longest side of the shape's bounding box, m."""
    return max(2.0 * s.radius, s.height) if s.type == "cylinder" else max(s.size)


def _larger(a: ShapeSpec, b: ShapeSpec) -> bool:
    """``a``'s longest side exceeds ``b``'s by :data:`DISTRACTOR_MIN_GROWTH` at least: ``b``'s
    model, in whatever pose it is fitted, leaves part of ``a`` unexplained."""
    return _longest_side(a) - _longest_side(b) >= DISTRACTOR_MIN_GROWTH - 1e-9


def _distractors(r: _Reader, folder: Path, d: Any, objects: dict[str, ObjectSpec], taken: set[str]) -> dict[str, ObjectSpec]:
    out = {}
    for name, x in r.obj(d, "distractors").items():
        where = f"distractors.{name}"
        x = r.obj(x, where)
        r.keys(x, where, {"like", "shape", "rgba", "mass_kg", "pose", "random"}, {"pose"})
        if name in objects or name in taken:
            raise r.fail(where, f"{name!r} already names an object, a part or an appliance of the task")
        like = None
        if "like" in x:
            ln = r.text(x, "like", where)
            if ln not in objects:
                raise r.fail(f"{where}.like", f"unknown object {ln!r}; known: {sorted(objects)}")
            like = objects[ln]
        elif "shape" not in x:
            raise r.fail(where, "needs 'shape' or 'like' (an object whose shape it copies)")
        shape = _shape(r, folder, x["shape"], f"{where}.shape") if "shape" in x else like.shape  # type: ignore[union-attr]
        rgba = r.vec(x, "rgba", where, 4, like.rgba if like is not None else (0.8, 0.8, 0.8, 1.0))
        if not all(0.0 <= c <= 1.0 for c in rgba):
            raise r.fail(f"{where}.rgba", f"components must be in [0, 1], got {rgba}")
        for on, o in objects.items():
            colour = _hue_distance(rgba[:3], o.rgba[:3])
            if colour < DISTRACTOR_MIN_COLOUR and not _larger(shape, o.shape):
                raise r.fail(where, f"looks like object {on!r} (colour {colour:.2f} RGB away, not larger): differ in colour by "
                                    f">= {DISTRACTOR_MIN_COLOUR} or have a side >= {DISTRACTOR_MIN_GROWTH} m longer than "
                                    "its longest, or the robot cannot tell them apart")
        mass = r.num(x, "mass_kg", where, like.mass if like is not None else 0.15, 0.001, 5.0)
        radius = shape.radius if shape.type == "cylinder" else 0.5 * min(shape.size[:2])
        out[name] = ObjectSpec(name, shape, rgba, mass, (), _placement(r, x, where, "pose"),  # type: ignore[arg-type]
                               GraspSpec(radius=radius))
    return out


def _skips(r: _Reader, d: Any) -> tuple[RobotSkip, ...]:
    if not isinstance(d, list) or len(d) > MAX_ITEMS:
        raise r.fail("skips", "must be a list of {\"words\": [...], \"reason\": \"...\"}")
    out = []
    for i, x in enumerate(d):
        where = f"skips[{i}]"
        x = r.obj(x, where)
        r.keys(x, where, {"words", "reason"}, {"words", "reason"})
        words = r.words(x, where)
        if not words:
            raise r.fail(f"{where}.words", "must name at least one word")
        out.append(RobotSkip(words, r.text(x, "reason", where)))
    return tuple(out)


def shipped_tasks_folder() -> Path:
    """Where the package's own task folders live."""
    return Path(str(resources.files("manualbot") / "data" / "tasks"))


def task_names() -> list[str]:
    """Names of the shipped tasks."""
    root = shipped_tasks_folder()
    return sorted(p.name for p in root.iterdir() if (p / "task.json").is_file()) if root.is_dir() else []


def _resolve(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.is_dir():
        return p
    if isinstance(name_or_path, str) and "/" not in name_or_path and name_or_path in task_names():
        return shipped_tasks_folder() / name_or_path
    raise InvalidInput(f"{str(name_or_path)!r} is neither a task folder nor a shipped task; shipped: {', '.join(task_names())}")


__all__ = [
    "FORMAT", "PART_KINDS", "CHECK_TYPES", "TaskSpec", "ApplianceSpec", "PartSpec", "ObjectSpec", "ShapeSpec", "Placement",
    "PressSpec", "GraspSpec", "HingeSpec", "PlaceSpec", "Behaviour", "PressEvent", "Latch", "Flow", "Condition", "CheckSpec",
    "DemoStep", "SceneSpec", "load_task", "task_names", "shipped_tasks_folder", "InsertSpec", "FillSpec", "Timer", "RobotSkip",
]
