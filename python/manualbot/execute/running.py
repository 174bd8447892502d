"""One execution: a fresh simulated world, the robot acting in it, the verifier's verdict.

The two sides meet only here. The world side builds the scene from the task folder at the
trial's placements, runs it (:class:`~manualbot.sim.runtime.SimWorld`) and offers the robot a
:class:`~manualbot.sim.backend.SimBackend` (camera frames with sensor noise, joint and gripper
state, commands) and its IK. The robot side (:func:`manualbot.execute.registry.run_steps`) sees
nothing else: it perceives the appliances and objects in the camera frames from the models it
was given. After the robot is done, the verifier reads the simulator's truth: the task's checks,
and how far the robot's belief about each part and object was from where they really are.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from manualbot.atomicio import write_text
from manualbot.errors import ExecutionError, ManualbotError
from manualbot.execute import skills as sk
from manualbot.execute.grounding import Grounder
from manualbot.execute.learning import Knowledge, learn
from manualbot.execute.registry import Environment, run_steps
from manualbot.execute.stages import Progress, Stage, StageRecord, to_json
from manualbot.execute.world_model import Frame, SceneModel
from manualbot.sim.backend import SimBackend
from manualbot.sim.ik import make_ik
from manualbot.sim.report import write_report
from manualbot.sim.runtime import SimWorld
from manualbot.sim.scene import build_world, sample_placements
from manualbot.sim.video import RunRecorder
from manualbot.sim.verify import Check, verify
from manualbot.task_folder import TaskSpec, load_task
from manualbot.tracking.formats import load_recording
from manualbot.tracking.recording import Demonstration


@dataclass
class RunResult:
    """Outcome of one run: ``success``, the ``checks``, per-stage ``timings`` (s), the report
    folder (``report_dir``, None without ``out``), and why it failed (``failure``).

    ``located`` holds the verifier's measurement of the robot's belief: per part and object the
    distance (m) between where the robot last perceived it and where it was then."""

    task: str
    seed: int
    success: bool
    checks: dict[str, Check] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    report_dir: Path | None = None
    failure: str = ""
    stages: list[StageRecord] = field(default_factory=list)
    skills: list[sk.SkillResult] = field(default_factory=list)
    placements: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    located: dict[str, float] = field(default_factory=dict)
    perception: list[dict[str, Any]] = field(default_factory=list)
    appliance: dict[str, Any] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)

    @property
    def errors(self) -> list[str]:
        return [f"{s.name}: {s.message}" for s in self.stages if s.status == "failed"]

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": "manualbot.run/2",
            "task": self.task, "seed": self.seed, "success": self.success, "failure": self.failure,
            "errors": self.errors,
            "checks": {k: v.to_dict() for k, v in self.checks.items()},
            "timings_s": {k: round(v, 4) for k, v in self.timings.items()},
            "stages": [s.to_dict() for s in self.stages],
            "sources": self.sources,
            "placements_true": {k: list(v) for k, v in self.placements.items()},
            "located_error_m": self.located,
            "perception": self.perception,
            "appliance": self.appliance,
            "skills": [s.to_dict() for s in self.skills],
        }


class _Stop(Exception):
    """Internal: a stage failed; the run ends with its message."""


def execute_once(knowledge: Knowledge, placements: dict[str, tuple[float, float, float]] | None, seed: int = 0, *,
                 record: bool = False, progress: Progress | None = None, video: Path | None = None) -> tuple[RunResult, dict[str, Any]]:
    """Stages 7-9 in a fresh world at ``placements`` (default nominal): the robot perceives and
    executes, then the verifier checks. Returns the result and, with ``record``, the artefacts
    for a report (trajectories, joint log, snapshots, the perception frame); with ``video`` an
    MP4 of the run from the overview camera is written there."""
    spec = knowledge.task
    res = RunResult(spec.name, seed, False)
    res.stages = list(knowledge.stages)
    art: dict[str, Any] = {}
    if not knowledge.ok:
        res.failure = knowledge.failure
        return res, art
    try:
        world = build_world(spec, placements, with_arm=True, clutter=True, seed=seed)
    except ManualbotError as err:
        res.stages.append(StageRecord("scene", "failed", 0.0, "", f"{type(err).__name__}: {err}"))
        res.failure = res.stages[-1].message
        return res, art
    res.placements = dict(world.placements)
    sim = SimWorld(world)
    recorder = RunRecorder(sim, video) if video is not None else None
    robot = SimBackend(sim, log_every=10 if record or recorder else 0, seed=seed, on_step=recorder)
    ik = make_ik(world)
    motion = sk.DmpMotion(knowledge.primitives) if knowledge.primitives else sk.MinJerkMotion()
    res.sources = {
        "ik": ik.name,
        "motion": "DMP library (learned from the demonstration)" if knowledge.primitives else "minimum jerk (no DMP library)",
        "perception": "appliances: their models rendered and aligned by ICP; objects: VFH matching, CRH + ICP, colour",
    }
    ctx = sk.SkillContext(robot, ik, motion)
    st = res.stages
    snaps: list[tuple[str, np.ndarray]] | None = [] if record else None

    def snap(label: str) -> None:  # the report's image strip: a world-side camera, not the robot's
        if snaps is not None:
            rgb, _ = sim.render("overview", depth=False, width=320, height=240)
            snaps.append((label, rgb))

    scene: SceneModel | None = None
    env: Environment | None = None
    try:
        sim.step(50)  # let the scene settle
        with Stage("perception", st, progress) as rec:
            rgb, depth, cam = robot.capture()
            scene = SceneModel(spec, cam)
            env = Environment(spec, ctx, scene, knowledge.object_models, Grounder(spec), on_snapshot=snap)
            poses = scene.locate(Frame(rgb, depth, cam))
            rec.source = "; ".join(f"{n} at ({p.pose[0]:.3f}, {p.pose[1]:.3f}) m, yaw {np.degrees(p.pose[2]):.1f} deg, "
                                   f"ICP fitness {p.fitness:.2f}" for n, p in poses.items())
            if record:
                art["perception_frame"] = (rgb, depth, cam)
        if st[-1].status != "ok":
            raise _Stop(st[-1].message)
        snap("0. start")
        with Stage("execution", st, progress) as rec:
            done = run_steps(knowledge.steps, env)  # type: ignore[arg-type]
            rec.source = f"{len(done)} plan skills, {len(ctx.results)} motions, {sim.time:.1f} s simulated"
        if record:
            art["snapshots"] = snaps
        if st[-1].status != "ok":
            res.checks = verify(sim)
            raise _Stop(st[-1].message)
        with Stage("verification", st, progress) as rec:
            res.checks = verify(sim)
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
        if scene is not None:
            res.located = _belief_errors(sim, scene, env)
            scene.close()
        if env is not None:
            res.perception = env.perception_log
            if record and env.detections:
                art["detection"] = next(iter(env.detections.values()))
        res.appliance = sim.state.to_dict()
        res.skills = list(ctx.results)
        if recorder is not None:
            art["video"] = recorder.close()
        if record:
            art["log"] = robot.log.arrays()
            art["trajectories"] = [r.trajectory for r in ctx.results if r.trajectory is not None]
            art["cartesian"] = [(r.motion, r.cartesian) for r in ctx.results if r.cartesian is not None]
            art["joint_names"] = world.arm_joints
            art["dt"] = sim.dt
        sim.close()
    res.timings = {s.name: s.seconds for s in st}
    return res, art


def _belief_errors(sim: SimWorld, scene: SceneModel, env: Environment | None) -> dict[str, float]:
    """Verifier: distance (m) from each part's believed site to its true site, and from each
    perceived object's centre to its true centre when it was last seen (world side)."""
    out = {f"part:{p}": float(np.linalg.norm(scene.part_pose(p)[:3, 3] - sim.part_pose(p)[:3, 3])) for p in sim.world.task.parts}
    if env is not None:
        for name, d in env.detections.items():
            true = np.asarray(sim.world.placements[name][:2])
            out[f"object:{name}"] = float(np.linalg.norm(d.position[:2] - true)) if env.holding != name else float("nan")
    return out


def trial_placements(task: TaskSpec, seed: int) -> dict[str, tuple[float, float, float]]:
    """The placements of run/trial ``seed``: every appliance and object drawn within its
    randomisation range (task.json ``random``)."""
    return sample_placements(task, np.random.default_rng([seed, 0x6375]))


def run_task(task: TaskSpec | str, seed: int = 0, out: str | Path | None = None, *, progress: Progress | None = None,
             placements: dict[str, tuple[float, float, float]] | None = None, demonstration: bool = True,
             manual: str | None = None, recording: str | Path | Demonstration | None = None) -> RunResult:
    """Run a task folder (a path or a shipped task's name) end to end with the things placed at
    ``placements`` (default: drawn from ``seed``) and the folder's manual (or ``manual`` text),
    learning from ``recording`` (a recorded demonstration: folder, NPZ, video folder or ROS bag;
    default: one rendered by the world-side demonstrator); write the report to ``out`` when
    given. Never raises for a failing stage: ``RunResult.failure`` says why."""
    spec = task if isinstance(task, TaskSpec) else load_task(task)
    t0 = time.perf_counter()
    demo = load_recording(recording) if isinstance(recording, (str, Path)) else recording
    knowledge = learn(spec, seed, progress, demonstration=demonstration, manual=manual, recording=demo)
    poses = placements if placements is not None else trial_placements(spec, seed)
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
    res, art = execute_once(knowledge, poses, seed, record=out is not None, progress=progress,
                            video=None if out is None else Path(out) / "run.mp4")
    res.timings["total"] = time.perf_counter() - t0
    if out is not None:
        t1 = time.perf_counter()
        res.report_dir = Path(out)
        write_report(res.report_dir, knowledge, res, art)
        res.timings["report"] = time.perf_counter() - t1
        write_text(res.report_dir / "summary.json", to_json(res.to_dict()))
    return res


__all__ = ["RunResult", "execute_once", "run_task", "trial_placements"]
