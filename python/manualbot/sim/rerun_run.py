"""The rerun recording of one run (``manualbot run --rerun PATH``, ``run_task(..., rerun=PATH)``):
the world side's artefacts of the run, laid out as :mod:`manualbot.viz_rerun` describes."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from manualbot.execute.learning import Knowledge
from manualbot.execute.perceive import MIN_SCORE, SEGMENT
from manualbot.perception import from_depth
from manualbot.perception.recognition import recognize
from manualbot.task_folder import ObjectSpec
from manualbot.viz_rerun import (
    PosedObject, RerunRecording, log_camera, log_detections, log_hand, log_plan_paths, log_robot, log_segmentation,
)

if TYPE_CHECKING:
    from manualbot.sim.trials import RunResult


def _object_half_size(spec: ObjectSpec) -> np.ndarray:
    """Half the extent (m) of a task object's box about its pose origin (base centre, z up)."""
    s = spec.shape
    if s.type == "cylinder":
        return np.array([s.radius, s.radius, s.height / 2])
    if s.type == "box":
        return np.asarray(s.size, float) / 2
    return np.full(3, spec.height / 2)


def record_run(path: str | os.PathLike[str], knowledge: Knowledge, result: RunResult, art: Mapping[str, Any]) -> Path:
    """The rerun recording of one run (see the module doc) from the artefacts
    :func:`manualbot.sim.trials.execute_once` collects with ``record=True``; the perception
    frame's clusters are segmented and recognised again with the robot's own settings
    (:mod:`manualbot.execute.perceive`), which gives the same clusters the robot saw."""
    with RerunRecording(path, recording_id=f"{result.task}-seed{result.seed}") as rec:
        rr = rec.rr
        rec.stream.log("run", rr.TextDocument(f"{result.task}, seed {result.seed}: "
                                              f"{'success' if result.success else 'failed: ' + result.failure}"), static=True)
        frame = art.get("perception_frame")
        if frame is not None:
            rgb, depth, cam = frame
            log_camera(rec, "world/camera", rgb, depth, cam, cam.T_world_camera)
            cloud = from_depth(np.asarray(depth, np.float32), cam.fx, cam.fy, cam.cx, cam.cy, depth_scale=1.0)
            for name, model in knowledge.object_models.items():
                dets = recognize(cloud, model.db, T_robot_camera=cam.T_world_camera, min_score=MIN_SCORE, **SEGMENT)
                labels = [f"{d.label} {d.score:.2f}" for d in dets]
                log_segmentation(rec, f"world/perception/{name}", cloud.points, dets, labels, T=cam.T_world_camera)
        objs = []
        for name, d in art.get("detections", {}).items():
            half = _object_half_size(knowledge.task.objects[name])
            centre = np.asarray(d.pose, float).copy()
            centre[:3, 3] = centre[:3, :3] @ np.array([0.0, 0.0, half[2]]) + centre[:3, 3]
            objs.append(PosedObject(name, centre, half, float(d.score)))
        log_detections(rec, "world/perception/detections", objs)
        if knowledge.hand is not None:
            log_hand(rec, "world/demonstration/hand", knowledge.hand)
        skills = result.skills
        paths = [(s.skill, s.motion, s.t_start, s.cartesian) for s in skills if s.cartesian is not None]
        log_plan_paths(rec, "world/robot/plan", paths)
        log = art.get("log")
        if log is not None:
            log_robot(rec, log, art.get("joint_names", ()), art.get("arm"))
    return Path(path)


__all__ = ["record_run"]
