"""Learning (robot side): manual -> plan; demonstration -> tracking -> segmentation -> DMP library.

Done once per task and shared by every execution: :func:`learn` reads the task folder's manual
(or a given text), plans it, grounds every plan target in the task's parts and objects, learns
the motions from the demonstration recording, and builds the recognition databases of the loose
objects the plan handles. The demonstration is a recording (RGB-D frames, intrinsics, camera
pose); here it is rendered by the world-side demonstrator, whose script the learner never sees.

Several recordings of the task are learned together: each is tracked and segmented on its own;
those whose segment label sequence agrees with the most common one are used (the others are
named in the segmentation stage's record); their i-th segments are the same movement, fitted
jointly (:meth:`~manualbot.dmp.DMP.fit_many`) with the spread of every basis weight kept
(:mod:`manualbot.multi_demo`), each expressed in the frame of its target in its own
demonstration's scene (:func:`~manualbot.execute.demo_scene.learn_motions_many`). Execution plays
the jointly fitted, typical motion.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from manualbot.dmp import PrimitiveLibrary
from manualbot.errors import ExecutionError, ManualbotError
from manualbot.execute.demo_scene import Candidate, learn_motions_many, perceive_demonstration
from manualbot.execute.grounding import Grounder
from manualbot.execute.motions import LearnedMotion
from manualbot.execute.perceive import ObjectModel, object_database
from manualbot.execute.stages import Progress, Stage, StageRecord
from manualbot.instructions import Extractor, TaskPlan
from manualbot.multi_demo import MAX_DEMOS, SegmentGroup, agreeing_demonstrations, group_agreeing, learn_library_groups
from manualbot.plan import Skill, SkillPlan, plan as make_plan
from manualbot.segmentation import Segment, Segmentation, segment_task
from manualbot.task_folder import TaskSpec, load_task
from manualbot.tracking.hand import HandTrajectory
from manualbot.tracking.recording import Demonstration
from manualbot.tracking.tracker import GloveTracker


@dataclass
class Knowledge:
    """What the robot learned before acting (shared by every trial of an evaluation)."""

    task: TaskSpec
    seed: int
    manual: str = ""
    task_plan: TaskPlan | None = None
    skill_plan: SkillPlan | None = None
    steps: list[Skill] = field(default_factory=list)  # the plan's skills, as executed
    demonstration_frames: int = 0  # of the first demonstration learned from
    hand: HandTrajectory | None = None  # the first demonstration learned from (the reference)
    segmentation: Segmentation | None = None  # ... and its segmentation
    library: PrimitiveLibrary | None = None
    learned_segments: list[Segment] = field(default_factory=list)  # the segments in the library, in order (each group's first)
    hands: list[HandTrajectory] = field(default_factory=list)  # every demonstration, in the order given
    segmentations: list[Segmentation] = field(default_factory=list)
    agreeing: list[int] = field(default_factory=list)  # the demonstrations learned from (majority label sequence)
    groups: list[SegmentGroup] = field(default_factory=list)  # library primitive i: its segment in each demonstration
    motions: dict[str, list[LearnedMotion]] = field(default_factory=dict)
    object_models: dict[str, ObjectModel] = field(default_factory=dict)
    stages: list[StageRecord] = field(default_factory=list)
    failure: str = ""

    @property
    def ok(self) -> bool:
        return not self.failure

    def motions_in_order(self) -> list[LearnedMotion]:
        """Every learned segment once, in demonstration order."""
        seen: dict[str, LearnedMotion] = {}
        for k, ms in self.motions.items():
            if k.endswith(":"):
                for m in ms:
                    seen.setdefault(m.label, m)
        return [seen[n] for n in sorted(seen)]


def learn(task: TaskSpec | str, seed: int = 0, progress: Progress | None = None, *, demonstration: bool = True,
          manual: str | None = None, recording: Demonstration | Sequence[Demonstration] | None = None,
          stages: list[StageRecord] | None = None) -> Knowledge:
    """Stages 1-6 on a task folder (or a shipped task's name).

    ``manual``: the manual's text (default: the folder's manual). ``recording``: the recorded
    demonstration to learn from (RGB-D frames, intrinsics, camera pose: all the robot gets of
    it), or several of the same task (see the module doc). ``demonstration=False`` skips
    learning motions (they are then minimum jerk).
    ``stages``: records of what came before (the recording's making), kept in front.
    """
    spec = task if isinstance(task, TaskSpec) else load_task(task)
    recordings = [recording] if isinstance(recording, Demonstration) else None if recording is None else list(recording)
    if recordings is not None and not 1 <= len(recordings) <= MAX_DEMOS:
        raise ExecutionError(f"learn needs 1..{MAX_DEMOS} demonstration recordings, got {len(recordings)}")
    k = Knowledge(spec, seed, stages=list(stages or []))
    st = k.stages
    grounder = Grounder(spec)
    with Stage("instructions", st, progress) as rec:
        k.manual = spec.manual if manual is None else manual
        k.task_plan = Extractor().extract(k.manual)
        rec.source = f"manualbot.instructions ({'given manual' if manual is not None else 'the task folder manual'}, {len(k.task_plan.actions)} actions)"
        if not k.task_plan.actions:
            raise ExecutionError("the manual has no usable action (no imperative step)")
    if st[-1].status != "ok":
        k.failure = st[-1].message
        return k
    with Stage("plan", st, progress) as rec:
        k.skill_plan = make_plan(k.task_plan, kind_of=grounder.kind_of)  # the task's part kinds settle unknown verbs
        k.steps = list(k.skill_plan.skills)
        rec.source = f"manualbot.plan ({len(k.steps)} skills, {sum(s.inserted for s in k.steps)} inserted)"
        if not k.steps:
            raise ExecutionError("the plan has no skill the robot can execute")
        problems = []
        for t in sorted({t for s in k.steps for t in (s.target, s.destination) if t}):
            try:
                g = grounder.ground(t)
                rec.source += f"; {t!r} -> {g.kind} {g.name}"
            except ExecutionError as err:
                problems.append(str(err))
        if problems:  # executed as far as the scene allows; the run stops at the first of these
            rec.source += "; not grounded: " + " | ".join(problems)
    if st[-1].status != "ok":
        k.failure = st[-1].message
        return k
    if demonstration:
        _learn_from_demonstration(k, recordings, progress)
        if k.failure:
            return k
    with Stage("object-models", st, progress) as rec:
        wanted = set()
        for s in k.steps:
            try:
                g = grounder.ground(s.target)
            except ExecutionError:
                continue
            if g.kind == "object":
                wanted.add(g.name)
        k.object_models = {n: object_database(spec.objects[n]) for n in sorted(wanted)}
        rec.source = "; ".join(f"{n}: {len(m.db)} virtual scans of its model" for n, m in k.object_models.items()) or "no loose object"
    if st[-1].status != "ok":
        k.failure = st[-1].message
        return k
    if recordings is not None and k.library is not None:
        _learn_motions_in_target_frames(k, recordings, progress)
    return k


def _learn_motions_in_target_frames(k: Knowledge, recordings: list[Demonstration], progress: Progress | None) -> None:
    """Each segment's DMP in the frame of what it acts on, found in its demonstration's scene."""
    assert k.library is not None
    with Stage("motion-frames", k.stages, progress) as rec:
        cands: list[list[Candidate]] = [[] for _ in recordings]
        unseen: list[str] = []
        for d in k.agreeing:  # each demonstration's own scene
            cands[d], notes = perceive_demonstration(k.task, recordings[d], k.object_models)
            unseen += [f"demo {d} {n}" if len(recordings) > 1 else n for n in notes]
        k.motions, left_out = learn_motions_many(k.library, k.hands, k.groups, cands)
        frames = [f"{m.label} -> {m.frame.kind}{' ' + m.frame.name if m.frame.name else ''}" for m in k.motions_in_order()]
        seen = "/".join(str(len(cands[d])) for d in k.agreeing)
        rec.source = f"demonstration scene{'s' if len(k.agreeing) > 1 else ''}: {seen} targets seen; " + "; ".join(frames)
        if len(recordings) > 1:
            rec.source += "; demonstrations per motion: " + ", ".join(
                f"{n} {len(k.library.meta(n)['frame_demos'])}" for n in k.library.labels)
        if unseen:
            rec.source += "; not seen (world frame): " + " | ".join(unseen)
        if left_out:
            rec.source += "; left out (another target than the other demonstrations'): " + " | ".join(left_out)
    if k.stages[-1].status != "ok":
        k.failure = k.stages[-1].message


def _learn_from_demonstration(k: Knowledge, recordings: list[Demonstration] | None, progress: Progress | None) -> None:
    st = k.stages
    if not recordings:
        with Stage("demonstration", st, progress):
            raise ExecutionError("no demonstration recording was given (pass recording=, or demonstration=False)")
        k.failure = st[-1].message
        return
    many = len(recordings) > 1
    with Stage("tracking", st, progress) as rec:
        for d, demo in enumerate(recordings):
            try:
                k.hands.append(GloveTracker(demo.intrinsics, demo.T_robot_camera).track(demo))
            except ManualbotError as err:
                if not many:
                    raise
                raise ExecutionError(f"demonstration {d}: {type(err).__name__}: {err}") from err
        valid = "/".join(f"{float(np.mean(h.valid)) * 100:.1f}" for h in k.hands)
        rec.source = f"glove tracker, {len(k.hands)} demonstrations, {valid} % frames valid" if many else \
            f"glove tracker, {valid} % frames valid"
    if st[-1].status != "ok":
        k.failure = st[-1].message
        return
    with Stage("segmentation", st, progress) as rec:
        k.segmentations = [segment_task(h) for h in k.hands]
        k.agreeing, others = agreeing_demonstrations(k.segmentations)
        ref = k.agreeing[0]
        k.hand, k.segmentation, k.demonstration_frames = k.hands[ref], k.segmentations[ref], int(len(recordings[ref].t))
        rec.source = f"{len(k.segmentation.segments)} segments, sub-actions {[s.label for s in k.segmentation.sub_actions]}"
        if many:
            rec.source += f"; learned from demonstrations {k.agreeing} (same label sequence)"
        if others:
            rec.source += "; left out (label sequence differs from the majority's): " + " | ".join(
                f"demo {d}: {q}" for d, q in others.items())
        if not k.segmentation.sub_actions:
            raise ExecutionError("the demonstration does not segment into sub-actions")
    if st[-1].status != "ok":
        k.failure = st[-1].message
        return
    with Stage("learning", st, progress) as rec:
        k.groups, lost = group_agreeing(k.hands, k.segmentations, k.agreeing)
        if not k.groups:
            raise ExecutionError("the hand was lost in every segment of the demonstration")
        k.library = learn_library_groups(k.hands, k.groups)
        k.learned_segments = [g.members[0][1] for g in k.groups]
        rec.source = f"PrimitiveLibrary with {len(k.library.labels)} DMPs: {k.library.labels}"
        if many:
            rec.source += "; demonstrations per DMP: " + ", ".join(str(len(g.members)) for g in k.groups)
        if lost:
            rec.source += f"; not learned (hand lost in them): {', '.join(lost if many else [n.split(' ', 2)[2] for n in lost])}"
    if st[-1].status != "ok":
        k.failure = st[-1].message


def learnable_segments(hand: HandTrajectory, segments: list[Segment]) -> list[Segment]:
    """The segments the hand was tracked through from end to end. One the camera lost the hand in
    (inside an appliance, behind a door) is not learned: its motion falls back to minimum jerk."""
    return [g for g in segments if bool(np.all(hand.valid[g.start:g.end + 1]))]


__all__ = ["Knowledge", "learn", "learnable_segments"]
