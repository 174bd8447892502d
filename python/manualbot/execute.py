"""The executor: manual + demonstration + perception -> skills -> robot, end to end.

``run_task("dispensing-water", seed=0, out=None) -> RunResult`` runs the whole chain of the
thesis in the MuJoCo simulation (tasks: :data:`TASKS` - ``dispensing-water``, thesis Exp. 3
``open-microwave-door``, and ``cooking-food``, Text 2 executed as far as the scene goes):

1. **instructions**: the embedded thermos-pot manual -> ``TaskPlan`` (``manualbot.instructions``);
2. **plan**: ``TaskPlan`` -> ``SkillPlan`` with the inferred pick-up (``manualbot.plan``);
3. **demonstration**: a synthetic gloved-hand demonstration rendered in the same scene
   (``manualbot.tracking.synth.render_demo``);
4. **tracking**: RGB-D frames -> ``HandTrajectory`` (``manualbot.tracking.GloveTracker``);
5. **segmentation**: -> labelled segments and sub-actions (``manualbot.segmentation``);
6. **learning**: one DMP per segment -> ``PrimitiveLibrary`` (``manualbot.dmp``);
7. **perception**: the cup found in the robot's Kinect depth frame by recognition + pose
   (``manualbot.perception`` via :mod:`manualbot.sim.perceive`);
8. **execution**: each plan skill grounded in the scene (cup, spout, keys), its motion a DMP
   rollout to the perceived goal (or minimum jerk when the library has no such motion) -> IK
   (``manualbot.kinematics``) -> joint trajectory -> :class:`~manualbot.sim.backend.SimBackend`;
9. **verification**: cup upright under the spout within 1 cm, Lock/Unlock and Push keys pressed,
   water in the cup.

Stages 1-6 are "learning" (:func:`learn`), done once; 7-9 are one execution
(:func:`execute_once`), repeated per trial by :func:`evaluate`. A stage whose module is not
installed is recorded as ``unavailable`` with its fallback (minimum-jerk motion without a DMP
library); a stage that fails on its input (a manual without usable action, a demonstration that
does not segment, a cup the camera cannot see, an unreachable goal) stops the run with the reason
in ``summary.json``.

With ``out=DIR`` a report folder is written: ``plan.json``, ``library.json``, ``trajectory.csv``
/ ``trajectory.json`` (commanded joint trajectory for an external controller),
``joints_measured.csv``, ``hand_trajectory.csv``, plots (``fig_*.png``), ``strip.png`` (the run
as an image strip) and ``summary.json`` (success, checks, errors, per-stage timings).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
import traceback
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from manualbot.errors import ExecutionError, InvalidInput, InvalidParameter, ManualbotError



@dataclass(frozen=True)
class TaskSpec:
    """A task the executor knows: where its instructions come from and how success is checked.

    ``manual`` names an embedded manual (``manualbot.instructions.load_default_manual``);
    ``text`` is the instruction text used when no manual for the appliance is embedded (the
    thesis's Text 2 sentence for the microwave); ``demo`` names the synthetic demonstration.
    """

    manual: str | None
    text: str | None
    demo: str


TASKS: dict[str, TaskSpec] = {
    "dispensing-water": TaskSpec("thermos_pot", None, "dispensing-water"),
    "open-microwave-door": TaskSpec(None, "Push the button and open the door.", "open-microwave-door"),
    # Text 2 of the thesis, executed as far as the scene and the skills go (there is no food)
    "cooking-food": TaskSpec(None, "Push the button and open the door. Place the food on the turntable or on the grill jack. "
                             "Select the function and cooking time required. Close the door and press the Start button.",
                             "open-microwave-door"),
}

DISPENSE_SECONDS = 5.0  # how long the Push key is held (s): ~150 ml at the pot's 30 ml/s
MIN_WATER_ML = 50.0
PLACE_TOLERANCE = 0.01  # m, cup axis to spout axis
DOOR_OPEN_TARGET = math.radians(84.0)  # the arc the hand drives the door to (the arm can still let go there)
DOOR_OPENED_DEG = 80.0  # thesis Exp. 3 success: door opened at least this far
UPRIGHT_DEG = 10.0

Progress = Callable[[str], None]


# ---- records ----------------------------------------------------------------------------------


@dataclass
class StageRecord:
    """One pipeline stage: ``status`` is ``ok``, ``failed``, ``unavailable`` or ``skipped``."""

    name: str
    status: str
    seconds: float = 0.0
    source: str = ""
    message: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"stage": self.name, "status": self.status, "seconds": round(self.seconds, 4), "source": self.source, "message": self.message}


@dataclass
class Check:
    """One verification check."""

    ok: bool
    value: float | None
    limit: str
    detail: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"ok": bool(self.ok), "value": None if self.value is None else float(self.value), "limit": self.limit, "detail": self.detail}


@dataclass
class PlanStep:
    """A plan skill grounded in the scene: what the executor will do."""

    skill: str
    target: str
    destination: str = ""
    inserted: bool = False
    action: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"skill": self.skill, "target": self.target, "destination": self.destination, "inserted": self.inserted, "action": self.action}


@dataclass
class Knowledge:
    """What the robot learned before acting (shared by every trial of an evaluation)."""

    task: str
    seed: int
    manual: str = ""
    task_plan: Any = None
    skill_plan: Any = None
    steps: list[PlanStep] = field(default_factory=list)
    demonstration_frames: int = 0
    hand: Any = None
    segmentation: Any = None
    library: Any = None
    primitives: dict[str, Any] = field(default_factory=dict)
    cup_model: Any = None
    stages: list[StageRecord] = field(default_factory=list)
    failure: str = ""

    @property
    def ok(self) -> bool:
        return not self.failure


@dataclass
class RunResult:
    """Outcome of one run: ``success``, the ``checks``, per-stage ``timings`` (s), the report
    folder (``report_dir``, None without ``out``), and why it failed (``failure``)."""

    task: str
    seed: int
    success: bool
    checks: dict[str, Check] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    report_dir: Path | None = None
    failure: str = ""
    stages: list[StageRecord] = field(default_factory=list)
    skills: list[Any] = field(default_factory=list)
    cup_pose: tuple[float, float, float] | None = None
    cup_detected: list[float] | None = None
    cup_detected_pose: list[list[float]] | None = None
    appliance: dict[str, Any] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)

    @property
    def errors(self) -> list[str]:
        return [f"{s.name}: {s.message}" for s in self.stages if s.status == "failed"]

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": "manualbot.run/1",
            "task": self.task, "seed": self.seed, "success": self.success, "failure": self.failure,
            "errors": self.errors,
            "checks": {k: v.to_dict() for k, v in self.checks.items()},
            "timings_s": {k: round(v, 4) for k, v in self.timings.items()},
            "stages": [s.to_dict() for s in self.stages],
            "sources": self.sources,
            "cup_pose_true": None if self.cup_pose is None else list(self.cup_pose),
            "cup_detected_m": self.cup_detected,
            "cup_detected_pose": self.cup_detected_pose,
            "appliance": self.appliance,
            "skills": [s.to_dict() for s in self.skills],
        }


class _Stage:
    """Times a stage and records its outcome; module ImportErrors become ``unavailable``."""

    def __init__(self, name: str, records: list[StageRecord], progress: Progress | None) -> None:
        self.rec = StageRecord(name, "ok")
        self.records = records
        self.progress = progress

    def __enter__(self) -> StageRecord:
        self.t0 = time.perf_counter()
        if self.progress:
            self.progress(f"[{self.rec.name}] ...")
        return self.rec

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: Any) -> bool:
        self.rec.seconds = time.perf_counter() - self.t0
        if ev is not None:
            if isinstance(ev, ImportError):
                self.rec.status = "unavailable"
                self.rec.message = f"{type(ev).__name__}: {ev}"
            elif isinstance(ev, ManualbotError):
                self.rec.status = "failed"
                self.rec.message = f"{type(ev).__name__}: {ev}"
            else:  # a bug: keep the traceback in the report, never only a traceback on screen
                self.rec.status = "failed"
                self.rec.message = f"internal error {type(ev).__name__}: {ev} | " + traceback.format_exc(limit=4).replace("\n", " | ")
        self.records.append(self.rec)
        if self.progress:
            extra = f" ({self.rec.source})" if self.rec.source else ""
            msg = f": {self.rec.message}" if self.rec.message else ""
            self.progress(f"[{self.rec.name}] {self.rec.status} in {self.rec.seconds:.2f} s{extra}{msg}")
        return ev is None or isinstance(ev, Exception)


# ---- grounding ----------------------------------------------------------------------------------

#: Plan target words -> scene role (see ``manualbot.sim.scene.SITES``).
_GROUNDING: tuple[tuple[str, str], ...] = (
    ("lock", "lock_key"), ("unlock", "lock_key"), ("push", "push_key"), ("dispens", "push_key"),
    ("cup", "cup"), ("mug", "cup"), ("glass", "cup"), ("spout", "spout"), ("nozzle", "spout"),
    ("button", "microwave_button"), ("door", "door_handle"),
)


def ground(target: str) -> str:
    """Scene role of a plan target (``"Lock/Unlock key"`` -> ``"lock_key"``)."""
    t = target.lower()
    for word, role in _GROUNDING:
        if word in t:
            return role
    raise ExecutionError(f"the scene has nothing called {target!r}")


def _groundable(target: str) -> bool:
    try:
        ground(target)
    except ExecutionError:
        return False
    return True


def _steps_from_skill_plan(sp: Any) -> list[PlanStep]:
    return [PlanStep(s.name, s.target, s.destination, bool(s.inserted), s.action) for s in sp.skills]


# ---- learning (stages 1-6) -----------------------------------------------------------------------


def _motion_key(label: str, sub_action: str | None) -> str:
    return f"{label}:{sub_action or ''}"


def _library_entries(lib: Any) -> list[tuple[str, Any, dict[str, Any]]]:
    """(name, dmp, meta) of every primitive in a ``PrimitiveLibrary`` (duck-typed)."""
    labels = getattr(lib, "labels", None)
    if labels is None:
        raise InvalidInput(f"{type(lib).__name__} is not a PrimitiveLibrary (no labels)")
    names = list(labels() if callable(labels) else labels)
    out = []
    for n in names:
        dmp = lib.get(n) if hasattr(lib, "get") else lib[n]
        meta: Any = {}
        for attr in ("meta", "get_meta", "metadata"):
            m = getattr(lib, attr, None)
            if m is None:
                continue
            try:
                meta = m(n) if callable(m) else m[n]
            except (KeyError, TypeError):
                continue
            break
        out.append((n, dmp, dict(meta or {})))
    return out


def primitives_from_library(lib: Any) -> dict[str, Any]:
    """Motion key (``"reach:pick"``, ``"transport:place"``, ``"reach:press"``, ...) -> DMP, the
    first segment of each (label, sub-action) in demonstration order."""
    prims: dict[str, Any] = {}
    for _name, dmp, meta in _library_entries(lib):
        key = _motion_key(str(meta.get("label", "")), meta.get("sub_action"))
        prims.setdefault(key, dmp)
        prims.setdefault(_motion_key(str(meta.get("label", "")), None), dmp)
    return prims


def learn(task: str = "dispensing-water", seed: int = 0, progress: Progress | None = None, *, demonstration: bool = True,
          manual: str | None = None) -> Knowledge:
    """Stages 1-6: manual -> plan; demonstration -> tracking -> segmentation -> DMP library.

    ``manual``: the manual's text (default: the task's embedded manual).
    ``demonstration=False`` skips stages 3-6 (motions are then minimum jerk).
    """
    if task not in TASKS:
        raise InvalidInput(f"unknown task {task!r}; known: {', '.join(TASKS)}")
    k = Knowledge(task, seed)
    st = k.stages
    with _Stage("instructions", st, progress) as rec:
        from manualbot.instructions import Extractor, load_default_manual

        spec = TASKS[task]
        if manual is not None:
            k.manual, which = manual, "given manual"
        elif spec.manual is not None:
            k.manual, which = load_default_manual(spec.manual), f"{spec.manual} manual"
        else:
            k.manual, which = str(spec.text), "thesis Text 2 (no embedded microwave manual)"
        k.task_plan = Extractor().extract(k.manual)
        rec.source = f"manualbot.instructions ({which}, {len(k.task_plan.actions)} actions)"
        if not k.task_plan.actions:
            raise ExecutionError("the manual has no usable action (no imperative step)")
    if st[-1].status != "ok":
        k.failure = st[-1].message or "instructions unavailable"
        return k
    with _Stage("plan", st, progress) as rec:
        from manualbot.plan import plan as make_plan

        k.skill_plan = make_plan(k.task_plan)
        k.steps = _steps_from_skill_plan(k.skill_plan)
        rec.source = f"manualbot.plan ({len(k.steps)} skills, {sum(s.inserted for s in k.steps)} inserted)"
        if not k.steps:
            raise ExecutionError("the plan has no skill the robot can execute")
        missing = sorted({t for s in k.steps for t in (s.target, s.destination) if t and not _groundable(t)})
        if missing:  # executed as far as the scene allows; the run stops at the first of these
            rec.source += f"; not in the scene: {', '.join(missing)}"
    if st[-1].status != "ok":
        k.failure = st[-1].message or "planner unavailable"
        return k
    if demonstration:
        _learn_from_demonstration(k, progress)
        if k.failure:
            return k
    with _Stage("object-model", st, progress) as rec:
        k.cup_model = _cup_reference()
        rec.source = (f"object database of {len(k.cup_model.db)} virtual scans of the procedural cup mesh; "
                      "cup colour from the nominal scene")
    if st[-1].status != "ok":
        k.failure = st[-1].message
    return k


def _learn_from_demonstration(k: Knowledge, progress: Progress | None) -> None:
    st = k.stages
    demo = hand = seg = None
    with _Stage("demonstration", st, progress) as rec:
        from manualbot.tracking.synth import render_demo

        demo = render_demo(TASKS[k.task].demo, seed=k.seed, clutter=True, noise=True)
        k.demonstration_frames = int(len(demo.t))
        rec.source = f"synthetic gloved-hand demonstration, {k.demonstration_frames} RGB-D frames"
    if st[-1].status == "failed":
        k.failure = st[-1].message
        return
    if demo is not None:
        with _Stage("tracking", st, progress) as rec:
            from manualbot.tracking.tracker import GloveTracker

            hand = GloveTracker(demo.intrinsics, demo.T_robot_camera).track(demo)
            k.hand = hand
            valid = float(np.mean(hand.valid)) if hasattr(hand, "valid") else 1.0
            rec.source = f"glove tracker, {valid * 100:.1f} % frames valid"
        if st[-1].status == "failed":
            k.failure = st[-1].message
            return
    if hand is not None:
        with _Stage("segmentation", st, progress) as rec:
            from manualbot.segmentation import segment_task

            seg = segment_task(hand)
            k.segmentation = seg
            rec.source = f"{len(seg.segments)} segments, sub-actions {[s.label for s in seg.sub_actions]}"
            if not seg.sub_actions:
                raise ExecutionError("the demonstration does not segment into sub-actions")
        if st[-1].status == "failed":
            k.failure = st[-1].message
            return
    if seg is not None:
        with _Stage("learning", st, progress) as rec:
            from manualbot.segmentation import learn_library

            k.library = learn_library(hand, seg)
            k.primitives = primitives_from_library(k.library)
            rec.source = f"PrimitiveLibrary with {len(_library_entries(k.library))} DMPs: {sorted(k.primitives)}"
        if st[-1].status == "failed":
            k.failure = st[-1].message


def _cup_reference() -> Any:
    """The cup's object database (built once per run) and its colour, from the nominal scene."""
    from manualbot.sim.perceive import reference_model
    from manualbot.sim.runtime import SimWorld
    from manualbot.sim.scene import build_world

    w = build_world("dispensing-water", with_arm=False, clutter=False)
    with SimWorld(w) as s:
        s.step(50)
        rgb, depth = s.render()
        assert depth is not None
        return reference_model(rgb, depth, w.camera, s.cup_pose()[:3, 3])


# ---- execution (stages 7-9) ----------------------------------------------------------------------


class _Executor:
    """Runs grounded plan steps on a backend, with the perceived cup and the learned motions."""

    def __init__(self, sim: Any, robot: Any, ctx: Any, cup_position: np.ndarray | None, snapshots: list[tuple[str, np.ndarray]] | None) -> None:
        from manualbot.sim.scene import CUP_HEIGHT

        self.sim, self.robot, self.ctx = sim, robot, ctx
        self.cup = None if cup_position is None else np.asarray(cup_position, float)  # perceived cup axis
        self.grasp_offset = np.array([0.0, 0.0, 0.01])  # grasp 1 cm above the cup's centre
        self.cup_height = CUP_HEIGHT
        self.snapshots = snapshots
        self._grasp_R: dict[str, np.ndarray] = {}

    def _snap(self, label: str) -> None:
        if self.snapshots is not None:
            rgb, _ = self.sim.render("overview", depth=False, width=320, height=240)
            self.snapshots.append((label, rgb))

    def _press_face(self, role: str) -> tuple[np.ndarray, np.ndarray]:
        if role not in ("lock_key", "push_key", "microwave_button"):
            raise ExecutionError(f"{role} is not a key or button")
        T = self.sim.site_pose(role)
        return T[:3, 3], T[:3, 0]  # a key slides along its body's x axis

    def _place_position(self) -> np.ndarray:
        sp = self.sim.site_pose("spout")[:3, 3]
        return np.array([sp[0], sp[1], self.cup_height / 2 + 0.001]) + self.grasp_offset + np.array([0, 0, 0.003])

    def _door_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """Handle position and the approach direction (into the door, along its normal), world
        frame; the fingers close across the vertical bar."""
        T = self.sim.site_pose("door_handle")
        return T[:3, 3], T[:3, 0]

    def _grasp(self, role: str, target: str, reach: bool) -> Any:
        from manualbot.sim import skills as sk
        from manualbot.sim.scene import CUP_RADIUS, HANDLE_RADIUS

        if role == "cup":
            if self.cup is None:
                raise ExecutionError("the cup was not perceived")
            return sk.GraspingObject(target, self.cup + self.grasp_offset, CUP_RADIUS, R=self._grasp_R.get(role), reach=reach)
        if role == "door_handle":
            p, a = self._door_frame()
            R = sk.side_rotation(math.atan2(a[1], a[0]))
            return sk.GraspingObject(target, p, HANDLE_RADIUS, R=R, from_above=False, lift=0.0, pregrasp=0.08, reach=reach)
        raise ExecutionError(f"cannot grasp {target!r} ({role}) in this scene")

    def run(self, steps: list[PlanStep], dispense_seconds: float) -> list[Any]:
        from manualbot.sim import skills as sk

        results: list[Any] = []
        for i, s in enumerate(steps):
            nxt = steps[i + 1] if i + 1 < len(steps) else None
            prev_move = i > 0 and steps[i - 1].skill == "MovingToPos"
            try:
                role = ground(s.target)
            except ExecutionError as err:
                raise ExecutionError(f"step {i + 1} {s.skill} {s.target!r}: {err}; executed {i} of {len(steps)} plan skills") from err
            r: Any
            if s.skill == "MovingToPos":
                # the move that brings the hand to where the next skill starts: a learned reach
                if nxt is None or ground(nxt.target) != role:
                    raise ExecutionError(f"MovingToPos {s.target!r}: no following skill on it gives the goal")
                if nxt.skill == "GraspingObject":
                    g = self._grasp(role, s.target, True)
                    R = g.approach_rotation(self.ctx)
                    self._grasp_R[role] = R
                    goal = sk.pose(R, g._pregrasp_position(R))
                    r = sk.FollowingTrajectory("reach:pick", goal, 2.5, target=f"{s.target} pre-grasp").run(self.ctx)
                elif nxt.skill == "PressingButton":
                    face, d = self._press_face(role)
                    r = sk.FollowingTrajectory("reach:press", sk.PressingButton(s.target, face, d).pre_pose(), 2.5,
                                               target=f"{s.target} pre-press").run(self.ctx)
                else:
                    raise ExecutionError(f"no motion defined for MovingToPos before {nxt.skill}")
            elif s.skill == "GraspingObject":
                r = self._grasp(role, s.target, not prev_move).run(self.ctx)
            elif s.skill == "FollowingTrajectory" and role == "cup":
                if ground(s.destination or "spout") != "spout":
                    raise ExecutionError(f"cannot carry {s.target} to {s.destination!r} in this scene")
                place = self._place_position()
                R = sk.side_rotation(0.0)
                pre = place - 0.08 * R[:, 2] + np.array([0, 0, 0.02])
                r = sk.FollowingTrajectory("transport:place", sk.pose(R, pre), 2.5, target=f"{s.target} to {s.destination or 'spout'}").run(self.ctx)
                if r.ok:
                    r2 = sk.MovingToPos(sk.pose(R, place), 1.2, target=f"{s.target} set down").run(self.ctx)
                    r = r if r2.ok else r2
            elif s.skill in ("FollowingTrajectory", "RotatingObject") and role == "door_handle":
                # the door swings about its hinge: the hand follows the arc (no joint-space detour)
                hinge = self.sim.site_pose("door_hinge")[:3, 3]
                angle = DOOR_OPEN_TARGET - self.sim.door_angle()  # the hinge axis is +z
                saved = self.ctx.joint_space_fallback
                self.ctx.joint_space_fallback = False
                try:
                    r = sk.RotatingObject(s.target, hinge, np.array([0.0, 0.0, 1.0]), angle, duration=4.0).run(self.ctx)
                finally:
                    self.ctx.joint_space_fallback = saved
            elif s.skill == "ReleasingObject":
                r = sk.ReleasingObject(s.target).run(self.ctx)
            elif s.skill == "PressingButton":
                face, d = self._press_face(role)
                hold = dispense_seconds if role == "push_key" else 0.3
                snap = (lambda lab=f"{i + 1}. {s.skill} {s.target} (held)": self._snap(lab)) if role == "push_key" else None
                r = sk.PressingButton(s.target, face, d, hold=hold, while_held=snap, reach=not prev_move).run(self.ctx)
            else:
                raise ExecutionError(f"skill {s.skill} on {s.target!r} is not supported in this scene")
            results.append((s, r))
            self._snap(f"{i + 1}. {s.skill} {s.target}")
            if not r.ok:
                raise ExecutionError(f"step {i + 1} {s.skill} {s.target!r} failed: {r.reason}")
        return results


def execute_once(knowledge: Knowledge, cup_pose: tuple[float, float, float], seed: int = 0, *, record: bool = False,
                 progress: Progress | None = None, dispense_seconds: float = DISPENSE_SECONDS) -> tuple[RunResult, dict[str, Any]]:
    """Stages 7-9 in a fresh world with the cup at ``cup_pose``: perceive, execute, verify.

    Returns the result and, with ``record``, the artefacts for a report (trajectories, joint
    log, snapshots, the perception frame)."""
    from manualbot.sim import skills as sk
    from manualbot.sim.backend import SimBackend
    from manualbot.sim.ik import make_ik
    from manualbot.sim.perceive import locate_cup
    from manualbot.sim.runtime import SimWorld
    from manualbot.sim.scene import build_world

    res = RunResult(knowledge.task, seed, False, cup_pose=tuple(float(v) for v in cup_pose))  # type: ignore[arg-type]
    res.stages = list(knowledge.stages)
    art: dict[str, Any] = {}
    if not knowledge.ok:
        res.failure = knowledge.failure
        return res, art
    try:
        world = build_world(knowledge.task, cup_pose=cup_pose, with_arm=True, clutter=True, seed=seed)
    except ManualbotError as err:
        res.stages.append(StageRecord("scene", "failed", 0.0, "", f"{type(err).__name__}: {err}"))
        res.failure = res.stages[-1].message
        return res, art
    sim = SimWorld(world)
    robot = SimBackend(sim, log_every=10 if record else 0)
    ik = make_ik(world)
    motion = sk.DmpMotion(knowledge.primitives) if knowledge.primitives else sk.MinJerkMotion()
    res.sources = {
        "ik": ik.name,
        "motion": "DMP library (learned from the demonstration)" if knowledge.primitives else "minimum jerk (no DMP library)",
        "plan": "manualbot.plan",
        "perception": "manualbot.perception.recognition (VFH matching, CRH + ICP pose, verification; colour among look-alikes)",
    }
    ctx = sk.SkillContext(robot, ik, motion)
    st = res.stages
    det = None
    try:
        sim.step(50)  # let the scene settle
        needs_cup = any(_groundable(s.target) and ground(s.target) == "cup" for s in knowledge.steps)
        if needs_cup:
            with _Stage("perception", st, progress) as rec:
                rgb, depth, cam = robot.capture()
                scale = 1.0
                try:
                    from manualbot.tracking.synth import NoiseModel

                    rgb, depth = NoiseModel().apply(rgb, depth, np.random.default_rng(seed))
                    scale = 0.001
                    rec.source = "Kinect-like noise"
                except ImportError:
                    rec.source = "noise-free frame"
                det = locate_cup(rgb, depth, cam, knowledge.cup_model, depth_scale=scale)
                res.cup_detected = det.position.tolist()
                res.cup_detected_pose = np.round(det.pose, 6).tolist()
                err = float(np.linalg.norm(det.position[:2] - sim.cup_pose()[:2, 3]))
                rec.source += (f", cup recognised (score {det.score:.2f}) {err * 1000:.1f} mm from the truth among "
                               f"{det.clusters} objects ({det.candidates} cup-shaped)")
                if record:
                    art["perception"] = (rgb, depth, scale, det, cam)
            if st[-1].status != "ok":
                raise _Stop(st[-1].message)
        else:
            st.append(StageRecord("perception", "skipped", 0.0, "the plan handles no loose object; appliance parts from the scene map"))
        snaps: list[tuple[str, np.ndarray]] | None = [] if record else None
        ex = _Executor(sim, robot, ctx, None if det is None else det.position, snaps)
        if snaps is not None:
            ex._snap("0. start")
        with _Stage("execution", st, progress) as rec:
            done = ex.run(knowledge.steps, dispense_seconds)
            rec.source = f"{len(done)} plan skills, {len(ctx.results)} motions, {sim.time:.1f} s simulated"
        res.skills = list(ctx.results)
        if record:
            art["snapshots"] = snaps
        if st[-1].status != "ok":
            res.checks = verify(sim, knowledge.task)
            raise _Stop(st[-1].message)
        with _Stage("verification", st, progress) as rec:
            res.checks = verify(sim, knowledge.task)
            failed = [k for k, c in res.checks.items() if not c.ok]
            rec.source = "all checks passed" if not failed else f"failed: {', '.join(failed)}"
            if failed:
                raise ExecutionError("verification failed: " + "; ".join(f"{k} ({res.checks[k].detail})" for k in failed))
        res.success = st[-1].status == "ok"
        if not res.success:
            res.failure = st[-1].message
    except _Stop as stop:
        res.failure = str(stop)
    finally:
        res.appliance = sim.state.to_dict()
        res.skills = list(ctx.results)
        if record:
            art["log"] = robot.log.arrays()
            trajs = [r.trajectory for r in ctx.results if r.trajectory is not None]
            art["trajectories"] = trajs
            art["cartesian"] = [(r.motion, r.cartesian) for r in ctx.results if r.cartesian is not None]
            art["joint_names"] = world.arm_joints
            art["dt"] = sim.dt
        sim.close()
    res.timings = {s.name: s.seconds for s in st}
    return res, art


class _Stop(Exception):
    """Internal: a stage failed; the run ends with its message."""


def verify(sim: Any, task: str = "dispensing-water") -> dict[str, Check]:
    """The task's success checks on the simulator's state."""
    from manualbot.sim.scene import CUP_HEIGHT

    st = sim.state
    if task in ("open-microwave-door", "cooking-food"):
        deg = math.degrees(sim.door_angle())
        b = st.keys["microwave_button"]
        return {
            "button_pressed": Check(b.presses >= 1 and not st.door_latched, float(b.presses), ">= 1 press, door unlatched",
                                   f"{b.presses} presses, door {'latched' if st.door_latched else 'released'}"),
            "door_opened": Check(deg >= DOOR_OPENED_DEG, deg, f">= {DOOR_OPENED_DEG} deg", f"door open {deg:.1f} deg"),
        }

    cup = sim.cup_pose()
    spout = sim.site_pose("spout")[:3, 3]
    horiz = float(np.linalg.norm(cup[:2, 3] - spout[:2]))
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, float(cup[2, 2])))))
    st = sim.state
    water = st.water_in_cup * 1e6
    return {
        "cup_under_spout": Check(horiz <= PLACE_TOLERANCE, horiz, f"<= {PLACE_TOLERANCE} m", f"{horiz * 1000:.1f} mm from the spout axis"),
        "cup_upright": Check(tilt <= UPRIGHT_DEG and abs(cup[2, 3] - CUP_HEIGHT / 2) < 0.01, tilt, f"<= {UPRIGHT_DEG} deg, standing",
                             f"tilt {tilt:.1f} deg, centre at z = {cup[2, 3]:.3f} m"),
        "lock_key_pressed": Check(st.keys["lock_key"].presses >= 1 and not st.locked, float(st.keys["lock_key"].presses),
                                  ">= 1 press, pot unlocked", f"{st.keys['lock_key'].presses} presses, {'locked' if st.locked else 'unlocked'}"),
        "push_key_pressed": Check(st.keys["push_key"].presses >= 1, float(st.keys["push_key"].presses), ">= 1 press",
                                  f"{st.keys['push_key'].presses} presses, water ran {st.flow_time:.1f} s"),
        "water_in_cup": Check(water >= MIN_WATER_ML, water, f">= {MIN_WATER_ML} ml", f"{water:.0f} ml in the cup, {st.water_spilled * 1e6:.0f} ml spilled"),
    }


# ---- public entry points -------------------------------------------------------------------------


def trial_cup_pose(seed: int, task: str = "dispensing-water") -> tuple[float, float, float]:
    """The cup pose of run/trial ``seed``: displaced up to +-10 cm from the task's nominal pose
    and rotated at random."""
    from manualbot.sim.scene import sample_cup_pose

    return sample_cup_pose(np.random.default_rng([seed, 0x6375]), task=task)


def run_task(name: str, seed: int = 0, out: str | Path | None = None, *, progress: Progress | None = None,
             cup_pose: tuple[float, float, float] | None = None, demonstration: bool = True, manual: str | None = None) -> RunResult:
    """Run task ``name`` end to end (see module doc) with the cup at ``cup_pose`` (default: drawn
    from ``seed``) and the task's embedded manual (or ``manual`` text); write the report to
    ``out`` when given. Never raises for a failing stage: ``RunResult.failure`` says why."""
    if name not in TASKS:
        raise InvalidInput(f"unknown task {name!r}; known: {', '.join(TASKS)}")
    t0 = time.perf_counter()
    knowledge = learn(name, seed, progress, demonstration=demonstration, manual=manual)
    pose = cup_pose if cup_pose is not None else trial_cup_pose(seed, name)
    res, art = execute_once(knowledge, pose, seed, record=out is not None, progress=progress)
    res.timings["total"] = time.perf_counter() - t0
    if out is not None:
        from manualbot.sim.report import write_report

        t1 = time.perf_counter()
        res.report_dir = Path(out)
        write_report(res.report_dir, knowledge, res, art)
        res.timings["report"] = time.perf_counter() - t1
        (res.report_dir / "summary.json").write_text(to_json(res.to_dict()))
    return res


@dataclass
class EvalResult:
    """Outcome of :func:`evaluate`."""

    task: str
    seed: int
    trials: int
    successes: int
    failures: list[dict[str, Any]]
    timings: dict[str, float]
    results: list[dict[str, Any]] = field(default_factory=list)

    @property
    def success_rate(self) -> float:
        return self.successes / self.trials if self.trials else 0.0

    def to_dict(self, with_results: bool = False) -> dict[str, Any]:
        reasons: dict[str, int] = {}
        for f in self.failures:
            key = f["reason"].split(":")[0] if f["reason"] else "unknown"
            reasons[key] = reasons.get(key, 0) + 1
        d = {"task": self.task, "seed": self.seed, "trials": self.trials, "successes": self.successes,
             "success_rate": self.success_rate, "failures": self.failures, "failure_reasons": reasons,
             "timings_s": {k: round(v, 3) for k, v in self.timings.items()}}
        if with_results:
            d["results"] = self.results
        return d


def _trial_summary(res: RunResult, trial: int) -> dict[str, Any]:
    c = res.checks
    return {"trial": trial, "seed": res.seed, "success": res.success, "reason": res.failure,
            "cup_pose": list(res.cup_pose or ()), "cup_detected": res.cup_detected,
            "spout_distance_m": c["cup_under_spout"].value if "cup_under_spout" in c else None,
            "water_ml": c["water_in_cup"].value if "water_in_cup" in c else None,
            "seconds": sum(s.seconds for s in res.stages if s.name in ("perception", "execution", "verification"))}


def _run_chunk(task: str, seed: int, trials: list[int], demonstration: bool) -> tuple[list[dict[str, Any]], dict[str, float]]:
    t0 = time.perf_counter()
    k = learn(task, seed, None, demonstration=demonstration)
    t_learn = time.perf_counter() - t0
    out = []
    for i in trials:
        s = seed * 100003 + i + 1
        res, _ = execute_once(k, trial_cup_pose(s, task), s)
        out.append(_trial_summary(res, i))
    return out, {"learn": t_learn, "trials": time.perf_counter() - t0 - t_learn}


def evaluate(task: str = "dispensing-water", trials: int = 100, seed: int = 0, jobs: int | None = None,
             progress: Progress | None = None, demonstration: bool = True, ray_address: str | None = None) -> EvalResult:
    """Run ``trials`` executions with the cup displaced up to +-10 cm and rotated at random
    (trial i uses seed ``seed * 100003 + i + 1``), learning once per worker; ``jobs`` worker
    processes (default: CPU count, 1 = in this process). With ``ray_address`` (``"auto"`` for a
    running cluster, ``"local"`` for a local one; needs the ``ray`` extra) the ``jobs`` chunks
    run as Ray tasks instead."""
    if task not in TASKS:
        raise InvalidInput(f"unknown task {task!r}; known: {', '.join(TASKS)}")
    if trials < 1:
        raise InvalidParameter(f"trials must be >= 1, got {trials}")
    jobs = max(1, min(jobs or (os.cpu_count() or 1), trials))
    t0 = time.perf_counter()
    chunks = [list(range(j, trials, jobs)) for j in range(jobs)]
    rows: list[dict[str, Any]] = []
    learn_s: list[float] = []
    if ray_address is not None:
        for r, tm in _run_on_ray(ray_address, task, seed, chunks, demonstration):
            rows.extend(r)
            learn_s.append(tm["learn"])
    elif jobs == 1:
        r, tm = _run_chunk(task, seed, chunks[0], demonstration)
        rows, learn_s = r, [tm["learn"]]
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futs = [pool.submit(_run_chunk, task, seed, c, demonstration) for c in chunks]
            for f in futs:
                r, tm = f.result()
                rows.extend(r)
                learn_s.append(tm["learn"])
                if progress:
                    progress(f"worker done: {sum(x['success'] for x in r)}/{len(r)} successes")
    rows.sort(key=lambda x: x["trial"])
    wall = time.perf_counter() - t0
    secs = [r["seconds"] for r in rows]
    fails = [{"trial": r["trial"], "seed": r["seed"], "reason": r["reason"] or "unknown", "cup_pose": r["cup_pose"]} for r in rows if not r["success"]]
    timings = {"wall": wall, "learn_median": float(np.median(learn_s)), "trial_median": float(np.median(secs)), "trial_max": float(np.max(secs)), "jobs": float(jobs)}
    return EvalResult(task, seed, trials, sum(r["success"] for r in rows), fails, timings, rows)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def to_json(d: dict[str, Any], indent: int | None = 2) -> str:
    """JSON text of a result dict (numpy scalars and arrays converted)."""
    return json.dumps(d, indent=indent, default=_json_default)


def _run_on_ray(address: str, task: str, seed: int, chunks: list[list[int]], demonstration: bool) -> list[Any]:
    try:
        import ray
    except ImportError as err:
        from manualbot.errors import ModelNotFound

        raise ModelNotFound("Ray is not installed: pip install 'manualbot[distributed]'") from err
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=None if address == "local" else address, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(_run_chunk)
        return list(ray.get([remote.remote(task, seed, c, demonstration) for c in chunks]))
    finally:
        # Leave the process as we found it: a cluster connection we opened is closed again.
        if started_here:
            ray.shutdown()


def print_progress(msg: str) -> None:
    """Progress lines on stderr."""
    print(msg, file=sys.stderr, flush=True)


__all__ = [
    "RunResult", "EvalResult", "Check", "StageRecord", "Knowledge", "PlanStep", "run_task", "evaluate", "learn",
    "execute_once", "verify", "ground", "trial_cup_pose", "primitives_from_library", "TASKS",
]
