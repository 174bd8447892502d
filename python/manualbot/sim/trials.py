"""Trials (world side): a fresh simulated world, the robot acting in it, the verifier's verdict;
many of them for an evaluation.

The two sides meet only here. The world side builds the scene from the task folder at the
trial's placements, runs it (:class:`~manualbot.sim.runtime.SimWorld`) and offers the robot a
:class:`~manualbot.sim.backend.SimBackend` (camera frames with sensor noise, joint and gripper
state, commands) and its IK. The robot side (:func:`manualbot.execute.registry.run_steps`) sees
nothing else: it perceives the appliances and objects in the camera frames from the models it
was given. After the robot is done, the verifier reads the simulator's truth: the task's checks,
and how far the robot's belief about each part and object was from where they really are.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from manualbot.atomicio import write_text
from manualbot.errors import ExecutionError, InvalidParameter, ManualbotError, ModelNotFound
from manualbot.execute import skills as sk
from manualbot.execute.grounding import Grounder
from manualbot.execute.learning import Knowledge, learn
from manualbot.execute.registry import Environment, run_steps
from manualbot.execute.stages import Progress, Stage, StageRecord, to_json
from manualbot.multi_demo import MAX_DEMOS
from manualbot.execute.world_model import Frame, SceneModel
from manualbot.sim.backend import SimBackend
from manualbot.sim.demonstrator import render_demo
from manualbot.sim.disturbance import chain, draw_push
from manualbot.sim.human_motion import HumanStyle
from manualbot.sim.ik import make_ik
from manualbot.sim.report import write_report
from manualbot.sim.rerun_run import record_run
from manualbot.sim.runtime import SimWorld
from manualbot.sim.scene import build_world, sample_placements
from manualbot.sim.video import RunRecorder
from manualbot.sim.verify import Check, verify
from manualbot.task_folder import TaskSpec, load_task
from manualbot.tracking.formats import load_recording
from manualbot.tracking.recording import Demonstration
from manualbot.viz_rerun import rerun_module

Recording = str | Path | Demonstration  # a recording's path (any format load_recording reads) or one loaded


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
    push: dict[str, Any] | None = None  # the world-side disturbance, when there was one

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
            "push": self.push,
        }


class _Stop(Exception):
    """Internal: a stage failed; the run ends with its message."""


def execute_once(knowledge: Knowledge, placements: dict[str, tuple[float, float, float]] | None, seed: int = 0, *,
                 record: bool = False, progress: Progress | None = None, video: Path | None = None,
                 push: str | None = None) -> tuple[RunResult, dict[str, Any]]:
    """Stages 7-9 in a fresh world at ``placements`` (default nominal): the robot perceives and
    executes, then the verifier checks. Returns the result and, with ``record``, the artefacts
    for a report (trajectories, joint log, snapshots, the perception frame); with ``video`` an
    MP4 of the run from the overview camera is written there. ``push``: an object the world
    pushes 3-8 cm while the arm is on its way (:func:`~manualbot.sim.disturbance.draw_push`,
    drawn from ``seed``); the robot only sees it in its camera frames."""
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
    pusher = None
    if push is not None:
        try:
            pusher = draw_push(world, push, np.random.default_rng([seed, 0x70757368]))
        except ManualbotError as err:
            res.failure = f"push: {type(err).__name__}: {err}"
            return res, art
    sim = SimWorld(world)
    recorder = RunRecorder(sim, video) if video is not None else None
    log_every = 5 if pusher is not None else 10 if record or recorder else 0
    robot = SimBackend(sim, log_every=log_every, seed=seed, on_step=chain(pusher, recorder))
    ik = make_ik(world)
    motion = sk.DmpMotion(knowledge.motions) if knowledge.motions else sk.MinJerkMotion()
    res.sources = {
        "ik": ik.name,
        "motion": (f"DMP library learned from {_learned_from(knowledge)}, each motion in the frame of what it acts on"
                   if knowledge.motions else "minimum jerk (no DMP library)"),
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
            frame = Frame(rgb, depth, cam)
            poses = scene.locate(frame)
            env.survey(frame)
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
            waited = sim.run_out_timers()  # the appliance finishes its program before it is checked
            res.checks = verify(sim)
            failed = [k for k, c in res.checks.items() if not c.ok]
            rec.source = ("all checks passed" if not failed else f"failed: {', '.join(failed)}") + (
                f" (after the appliance's timers ran out, {waited:.1f} s)" if waited > 0 else "")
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
                art["detections"] = dict(env.detections)
        res.appliance = sim.state.to_dict()
        res.skills = list(ctx.results)
        res.push = None if pusher is None else pusher.to_dict()
        if recorder is not None:
            art["video"] = recorder.close()
        if record:
            art["log"] = robot.log.arrays()
            art["trajectories"] = [r.trajectory for r in ctx.results if r.trajectory is not None]
            art["cartesian"] = [(r.motion, r.cartesian) for r in ctx.results if r.cartesian is not None]
            art["joint_names"] = world.arm_joints
            art["arm"] = (world.T_world_base, world.chain)
            art["dt"] = sim.dt
        sim.close()
    res.timings = {s.name: s.seconds for s in st}
    return res, art


def _learned_from(k: Knowledge) -> str:
    n = len(k.agreeing)
    return "the demonstration" if n <= 1 else f"{n} demonstrations (each motion fitted on all of them: the typical one)"


def _belief_errors(sim: SimWorld, scene: SceneModel, env: Environment | None) -> dict[str, float]:
    """Verifier: distance (m) from each part's believed site to its true site, and from each
    perceived object's centre to its true centre when it was last seen (world side)."""
    out = {f"part:{p}": float(np.linalg.norm(scene.part_pose(p)[:3, 3] - sim.part_pose(p)[:3, 3])) for p in sim.world.task.parts}
    if env is not None:
        for name, d in env.detections.items():
            true = np.asarray(sim.world.placements[name][:2])
            out[f"object:{name}"] = float(np.linalg.norm(d.position[:2] - true)) if env.holding != name else float("nan")
    return out


@dataclass(frozen=True)
class HumanDemo:
    """The human-like demonstrator in a layout of its own: its style of moving is
    ``HumanStyle.draw(seed)``, the appliances and objects stand where :func:`demo_placements`
    puts them (never where the robot's trial finds them)."""

    appliance_shift_m: float = 0.03  # appliances with no range of their own move up to this in x and y
    appliance_yaw_deg: float = 5.0  # ... and turn up to this

    def __post_init__(self) -> None:
        if not (0.0 <= self.appliance_shift_m <= 0.2 and 0.0 <= self.appliance_yaw_deg <= 45.0):
            raise InvalidParameter(f"HumanDemo: appliance_shift_m must be in [0, 0.2] m and appliance_yaw_deg in [0, 45], "
                                   f"got {self.appliance_shift_m}, {self.appliance_yaw_deg}")


def demo_placements(task: TaskSpec, seed: int, appliance_shift_m: float = 0.0,
                    appliance_yaw_deg: float = 0.0) -> dict[str, tuple[float, float, float]]:
    """The demonstrator's own layout for ``seed``: every appliance and object drawn within its
    folder range from a random stream no trial uses; an appliance whose folder range is smaller
    than ``appliance_shift_m`` / ``appliance_yaw_deg`` is drawn within those instead (a person's
    kitchen is not the robot's)."""
    yaw = np.radians(appliance_yaw_deg)
    wide = {n: replace(a, placement=replace(a.placement, xy_range=max(a.placement.xy_range, appliance_shift_m),
                                            yaw_range=max(a.placement.yaw_range, yaw))) for n, a in task.appliances.items()}
    return sample_placements(replace(task, appliances=wide), np.random.default_rng([seed, 0x64656D6F]))


def demonstration_seed(seed: int, index: int) -> int:
    """The seed of demonstration ``index`` of a run with ``seed``: the first uses ``seed`` itself
    (one demonstration is what it always was), the others draw their own from a stream no trial
    uses, so every demonstration has its own clutter, noise, human style and layout."""
    if index == 0:
        return int(seed)
    return int(np.random.default_rng([int(seed), int(index), 0x6E646D6F]).integers(0, 2**63 - 1))


def rendered_demonstration(spec: TaskSpec, seed: int, stages: list[StageRecord], progress: Progress | None = None,
                           human: HumanDemo | None = None, count: int = 1) -> list[Demonstration] | None:
    """The world-side demonstrator performs the task ``count`` times (its own script, clutter,
    sensor noise; demonstration i from :func:`demonstration_seed`): the recordings the robot
    learns from; with ``human`` a human-like one, each time in its own layout with its own style.
    The stage is recorded in ``stages``; None when it fails."""
    if not 1 <= count <= MAX_DEMOS:
        raise InvalidParameter(f"demonstrations must be 1..{MAX_DEMOS}, got {count}")
    demos: list[Demonstration] = []
    with Stage("demonstration", stages, progress) as rec:
        said = []
        for i in range(count):
            s = demonstration_seed(seed, i)
            if human is None:
                demos.append(render_demo(spec, seed=s, clutter=True, noise=True))
                said.append(f"{len(demos[-1].t)} RGB-D frames")
            else:
                layout = demo_placements(spec, s, human.appliance_shift_m, human.appliance_yaw_deg)
                demos.append(render_demo(spec, seed=s, clutter=True, noise=True, placements=layout, style=HumanStyle.draw(s)))
                said.append(f"{len(demos[-1].t)} RGB-D frames; layout "
                            + ", ".join(f"{n} ({x:.3f}, {y:.3f}, {np.degrees(w):.0f} deg)" for n, (x, y, w) in layout.items()))
        kind = "synthetic gloved-hand demonstration" if human is None else "human-like gloved-hand demonstration in its own layout"
        kinds = "synthetic gloved-hand demonstrations" if human is None else \
            "human-like gloved-hand demonstrations, each in its own layout and style"
        rec.source = f"{kind}, {said[0]}" if count == 1 else f"{count} {kinds}: " + " | ".join(
            f"demo {i} (seed {demonstration_seed(seed, i)}) {x}" for i, x in enumerate(said))
    return demos if stages[-1].status == "ok" else None


def trial_placements(task: TaskSpec, seed: int) -> dict[str, tuple[float, float, float]]:
    """The placements of run/trial ``seed``: every appliance and object drawn within its
    randomisation range (task.json ``random``)."""
    return sample_placements(task, np.random.default_rng([seed, 0x6375]))


def run_task(task: TaskSpec | str, seed: int = 0, out: str | Path | None = None, *, progress: Progress | None = None,
             placements: dict[str, tuple[float, float, float]] | None = None, demonstration: bool = True,
             manual: str | None = None, recording: Recording | Sequence[Recording] | None = None,
             rerun: str | Path | None = None, human: HumanDemo | None = None, push: str | None = None,
             demos: int | None = None) -> RunResult:
    """Run a task folder (a path or a shipped task's name) end to end with the things placed at
    ``placements`` (default: drawn from ``seed``) and the folder's manual (or ``manual`` text),
    learning from ``recording`` (a recorded demonstration: folder, NPZ, video folder or ROS bag,
    or a list of several; default: ``demos`` (default 1) rendered by the world-side
    demonstrator, human-like, each in its own layout and style, with ``human``); write the report to ``out`` when given, and a rerun recording of the run to
    ``rerun`` (``.rrd``, :func:`manualbot.sim.rerun_run.record_run`; needs the ``viz`` extra);
    ``push``: an object the world pushes while the arm is on its way (see :func:`execute_once`).
    Never raises for a failing stage: ``RunResult.failure`` says why."""
    spec = task if isinstance(task, TaskSpec) else load_task(task)
    t0 = time.perf_counter()
    before: list[StageRecord] = []
    knowledge = _learn_from(spec, seed, demonstration, recording, human, demos, before, progress, manual)
    poses = placements if placements is not None else trial_placements(spec, seed)
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
    if rerun is not None:
        rerun_module()  # a missing extra fails before the run, not after it
    res, art = execute_once(knowledge, poses, seed, record=out is not None or rerun is not None, progress=progress,
                            video=None if out is None else Path(out) / "run.mp4", push=push)
    res.timings["total"] = time.perf_counter() - t0
    if out is not None:
        t1 = time.perf_counter()
        res.report_dir = Path(out)
        write_report(res.report_dir, knowledge, res, art)
        res.timings["report"] = time.perf_counter() - t1
        write_text(res.report_dir / "summary.json", to_json(res.to_dict()))
    if rerun is not None:
        record_run(rerun, knowledge, res, art)
    return res


# ---- evaluation: many trials -----------------------------------------------------------------


@dataclass
class EvalResult:
    """Outcome of :func:`evaluate`: successes, failures (with reasons), per-trial rows, timings."""

    task: str
    seed: int
    trials: int
    successes: int
    failures: list[dict[str, Any]]
    timings: dict[str, float]
    results: list[dict[str, Any]] = field(default_factory=list)
    learning: list[dict[str, Any]] = field(default_factory=list)  # the first worker's learning stages (what it learned from)

    @property
    def success_rate(self) -> float:
        return self.successes / self.trials if self.trials else 0.0

    def median(self, key: str) -> float | None:
        """Median over trials of a per-trial figure (``part_error_m``, ``placement_error_m``)."""
        v = [r[key] for r in self.results if r.get(key) is not None and np.isfinite(r[key])]
        return float(np.median(v)) if v else None

    def to_dict(self, with_results: bool = False) -> dict[str, Any]:
        reasons: dict[str, int] = {}
        for f in self.failures:
            key = f["reason"].split(":")[0] if f["reason"] else "unknown"
            reasons[key] = reasons.get(key, 0) + 1
        d = {"task": self.task, "seed": self.seed, "trials": self.trials, "successes": self.successes,
             "success_rate": self.success_rate, "median_part_error_m": self.median("part_error_m"),
             "median_object_error_m": self.median("object_error_m"), "median_placement_error_m": self.median("placement_error_m"),
             "failures": self.failures, "failure_reasons": reasons, "timings_s": {k: round(v, 3) for k, v in self.timings.items()},
             "learning": self.learning}
        online = [o for r in self.results for o in r.get("online_reach", [])]
        if online:
            d["online_reach"] = {"reaches": len(online), "goal_changes": sum(o["goal_changes"] for o in online),
                                 "min_perception_hz": min(o["perception_hz"] for o in online),
                                 "max_peak_acceleration_ratio": max(o["peak_acceleration_ratio"] for o in online)}
        if with_results:
            d["results"] = self.results
        return d


def _trial_summary(res: RunResult, trial: int) -> dict[str, Any]:
    parts = [v for k, v in res.located.items() if k.startswith("part:") and np.isfinite(v)]
    objs = [v for k, v in res.located.items() if k.startswith("object:") and np.isfinite(v)]
    dist = [c.value for c in res.checks.values() if c.limit.endswith(" m") and c.value is not None]
    failed = [s.name for s in res.stages if s.status == "failed"]
    return {"trial": trial, "seed": res.seed, "success": res.success, "reason": res.failure,
            "stage": failed[0] if failed else ("" if res.success else "unknown"),
            "placements": {k: list(v) for k, v in res.placements.items()},
            "part_error_m": float(np.median(parts)) if parts else None,
            "object_error_m": float(np.median(objs)) if objs else None,
            "placement_error_m": float(max(dist)) if dist else None,
            "seconds": sum(s.seconds for s in res.stages if s.name in ("perception", "execution", "verification")),
            "push": res.push, "online_reach": [s.details for s in res.skills if s.skill == "OnlineReach"]}


def demonstration_count(recordings: int, demos: int | None) -> int:
    """How many demonstrations a run learns from: ``demos`` (default 1), or the number of
    recordings given, which ``demos`` must then match."""
    if demos is not None and not 1 <= demos <= MAX_DEMOS:
        raise InvalidParameter(f"demos must be 1..{MAX_DEMOS}, got {demos}")
    if recordings and demos is not None and demos != recordings:
        raise InvalidParameter(f"{recordings} recordings were given but demos={demos}; give as many recordings as demonstrations")
    if recordings > MAX_DEMOS:
        raise InvalidParameter(f"at most {MAX_DEMOS} recordings, got {recordings}")
    return recordings or demos or 1


def _learn_from(spec: TaskSpec, seed: int, demonstration: bool, recording: Recording | Sequence[Recording] | None,
                human: HumanDemo | None, demos: int | None, before: list[StageRecord], progress: Progress | None,
                manual: str | None = None) -> Knowledge:
    """Learning for a run or a worker: from the recordings given, else from ``demos`` rendered ones."""
    given = [] if recording is None else [recording] if isinstance(recording, (str, Path, Demonstration)) else list(recording)
    count = demonstration_count(len(given), demos)
    recs: list[Demonstration] | None = [r if isinstance(r, Demonstration) else load_recording(r) for r in given] or None
    if demonstration and recs is None:
        recs = rendered_demonstration(spec, seed, before, progress, human, count)
    k = learn(spec, seed, progress, demonstration=demonstration and recs is not None, manual=manual, recording=recs,
              stages=before)
    if demonstration and recs is None:
        k.failure = before[-1].message
    return k


def _run_chunk(task: str, seed: int, trials: list[int], demonstration: bool,
               recording: list[str] | None = None, human: HumanDemo | None = None, push: str | None = None,
               progress: Progress | None = None, demos: int | None = None
               ) -> tuple[list[dict[str, Any]], dict[str, float], list[dict[str, Any]]]:
    t0 = time.perf_counter()
    spec = load_task(task)
    k = _learn_from(spec, seed, demonstration, recording, human, demos, [], None)
    t_learn = time.perf_counter() - t0
    out = []
    for i in trials:
        s = seed * 100003 + i + 1
        res, _ = execute_once(k, trial_placements(spec, s), s, push=push)
        out.append(_trial_summary(res, i))
        if progress:
            progress(f"{spec.name} trial {i + 1}/{len(trials)}: {'success' if res.success else 'failed'}")
    return out, {"learn": t_learn, "trials": time.perf_counter() - t0 - t_learn}, [st.to_dict() for st in k.stages]


def evaluate(task: TaskSpec | str, trials: int = 100, seed: int = 0, jobs: int | None = None,
             progress: Progress | None = None, demonstration: bool = True, ray_address: str | None = None,
             recording: str | Path | Sequence[str | Path] | None = None, human: HumanDemo | None = None,
             push: str | None = None, demos: int | None = None) -> EvalResult:
    """Run ``trials`` executions with every appliance and object placed at random within its
    task-folder range (trial i uses seed ``seed * 100003 + i + 1``), learning once per worker;
    ``jobs`` worker processes (default: CPU count, 1 = in this process). With ``ray_address``
    (``"auto"`` for a running cluster, ``"local"`` for a local one; needs the ``ray`` extra) the
    chunks run as Ray tasks instead. ``recording``: learn from this recorded demonstration
    (path), or these, instead of rendered ones; ``demos``: how many to render (default 1);
    ``human``: render human-like ones, each in its own layout;
    ``push``: in every trial the world pushes this object while the arm is on its way."""
    spec = task if isinstance(task, TaskSpec) else load_task(task)
    folder = str(spec.folder)
    paths = [] if recording is None else [recording] if isinstance(recording, (str, Path)) else list(recording)
    rec = [str(Path(r).resolve()) for r in paths] or None
    demonstration_count(len(paths), demos)  # bad counts fail here, not in every worker
    if trials < 1:
        raise InvalidParameter(f"trials must be >= 1, got {trials}")
    if jobs is not None and jobs < 1:
        raise InvalidParameter(f"jobs must be >= 1, got {jobs}")
    jobs = max(1, min(jobs or (os.cpu_count() or 1), trials))
    t0 = time.perf_counter()
    chunks = [list(range(j, trials, jobs)) for j in range(jobs)]
    rows: list[dict[str, Any]] = []
    learn_s: list[float] = []
    learning: list[dict[str, Any]] = []
    if ray_address is not None:
        for r, tm, lr in _run_on_ray(ray_address, folder, seed, chunks, demonstration, rec, human, push, demos):
            rows.extend(r)
            learn_s.append(tm["learn"])
            learning = learning or lr
    elif jobs == 1:
        r, tm, learning = _run_chunk(folder, seed, chunks[0], demonstration, rec, human, push, progress, demos)
        rows, learn_s = r, [tm["learn"]]
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futs = [pool.submit(_run_chunk, folder, seed, c, demonstration, rec, human, push, None, demos) for c in chunks]
            for f in futs:
                r, tm, lr = f.result()
                rows.extend(r)
                learn_s.append(tm["learn"])
                learning = learning or lr
                if progress:
                    progress(f"worker done: {sum(x['success'] for x in r)}/{len(r)} successes")
    rows.sort(key=lambda x: x["trial"])
    wall = time.perf_counter() - t0
    secs = [r["seconds"] for r in rows]
    fails = [{"trial": r["trial"], "seed": r["seed"], "reason": r["reason"] or "unknown", "placements": r["placements"]}
             for r in rows if not r["success"]]
    timings = {"wall": wall, "learn_median": float(np.median(learn_s)), "trial_median": float(np.median(secs)),
               "trial_max": float(np.max(secs)), "jobs": float(jobs)}
    return EvalResult(spec.name, seed, trials, sum(r["success"] for r in rows), fails, timings, rows, learning)


def _run_on_ray(address: str, task: str, seed: int, chunks: list[list[int]], demonstration: bool,
                recording: list[str] | None, human: HumanDemo | None = None, push: str | None = None,
                demos: int | None = None) -> list[Any]:
    try:
        import ray
    except ImportError as err:
        raise ModelNotFound("Ray is not installed: pip install 'manualbot[distributed]'") from err
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=None if address == "local" else address, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(_run_chunk)
        return list(ray.get([remote.remote(str(Path(task)), seed, c, demonstration, recording, human, push, None, demos)
                             for c in chunks]))
    finally:
        # Leave the process as we found it: a cluster connection we opened is closed again.
        if started_here:
            ray.shutdown()


__all__ = ["RunResult", "EvalResult", "HumanDemo", "execute_once", "run_task", "trial_placements", "demo_placements", "evaluate",
           "demonstration_seed", "demonstration_count", "rendered_demonstration"]
