"""Evaluation: one learned robot, many executions with things placed at random."""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from manualbot.errors import InvalidParameter, ModelNotFound
from manualbot.execute.learning import learn
from manualbot.execute.running import RunResult, execute_once, trial_placements
from manualbot.execute.stages import Progress
from manualbot.task_folder import TaskSpec, load_task
from manualbot.tracking.formats import load_recording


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
             "failures": self.failures, "failure_reasons": reasons, "timings_s": {k: round(v, 3) for k, v in self.timings.items()}}
        if with_results:
            d["results"] = self.results
        return d


def _trial_summary(res: RunResult, trial: int) -> dict[str, Any]:
    parts = [v for k, v in res.located.items() if k.startswith("part:") and np.isfinite(v)]
    objs = [v for k, v in res.located.items() if k.startswith("object:") and np.isfinite(v)]
    dist = [c.value for c in res.checks.values() if c.limit.endswith(" m") and c.value is not None]
    return {"trial": trial, "seed": res.seed, "success": res.success, "reason": res.failure,
            "placements": {k: list(v) for k, v in res.placements.items()},
            "part_error_m": float(np.median(parts)) if parts else None,
            "object_error_m": float(np.median(objs)) if objs else None,
            "placement_error_m": float(max(dist)) if dist else None,
            "seconds": sum(s.seconds for s in res.stages if s.name in ("perception", "execution", "verification"))}


def _run_chunk(task: str, seed: int, trials: list[int], demonstration: bool,
               recording: str | None = None) -> tuple[list[dict[str, Any]], dict[str, float]]:
    t0 = time.perf_counter()
    spec = load_task(task)
    k = learn(spec, seed, None, demonstration=demonstration, recording=None if recording is None else load_recording(recording))
    t_learn = time.perf_counter() - t0
    out = []
    for i in trials:
        s = seed * 100003 + i + 1
        res, _ = execute_once(k, trial_placements(spec, s), s)
        out.append(_trial_summary(res, i))
    return out, {"learn": t_learn, "trials": time.perf_counter() - t0 - t_learn}


def evaluate(task: TaskSpec | str, trials: int = 100, seed: int = 0, jobs: int | None = None,
             progress: Progress | None = None, demonstration: bool = True, ray_address: str | None = None,
             recording: str | Path | None = None) -> EvalResult:
    """Run ``trials`` executions with every appliance and object placed at random within its
    task-folder range (trial i uses seed ``seed * 100003 + i + 1``), learning once per worker;
    ``jobs`` worker processes (default: CPU count, 1 = in this process). With ``ray_address``
    (``"auto"`` for a running cluster, ``"local"`` for a local one; needs the ``ray`` extra) the
    chunks run as Ray tasks instead. ``recording``: learn from this recorded demonstration
    (path) instead of a rendered one."""
    spec = task if isinstance(task, TaskSpec) else load_task(task)
    folder = str(spec.folder)
    rec = None if recording is None else str(Path(recording).resolve())
    if trials < 1:
        raise InvalidParameter(f"trials must be >= 1, got {trials}")
    if jobs is not None and jobs < 1:
        raise InvalidParameter(f"jobs must be >= 1, got {jobs}")
    jobs = max(1, min(jobs or (os.cpu_count() or 1), trials))
    t0 = time.perf_counter()
    chunks = [list(range(j, trials, jobs)) for j in range(jobs)]
    rows: list[dict[str, Any]] = []
    learn_s: list[float] = []
    if ray_address is not None:
        for r, tm in _run_on_ray(ray_address, folder, seed, chunks, demonstration, rec):
            rows.extend(r)
            learn_s.append(tm["learn"])
    elif jobs == 1:
        r, tm = _run_chunk(folder, seed, chunks[0], demonstration, rec)
        rows, learn_s = r, [tm["learn"]]
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futs = [pool.submit(_run_chunk, folder, seed, c, demonstration, rec) for c in chunks]
            for f in futs:
                r, tm = f.result()
                rows.extend(r)
                learn_s.append(tm["learn"])
                if progress:
                    progress(f"worker done: {sum(x['success'] for x in r)}/{len(r)} successes")
    rows.sort(key=lambda x: x["trial"])
    wall = time.perf_counter() - t0
    secs = [r["seconds"] for r in rows]
    fails = [{"trial": r["trial"], "seed": r["seed"], "reason": r["reason"] or "unknown", "placements": r["placements"]}
             for r in rows if not r["success"]]
    timings = {"wall": wall, "learn_median": float(np.median(learn_s)), "trial_median": float(np.median(secs)),
               "trial_max": float(np.max(secs)), "jobs": float(jobs)}
    return EvalResult(spec.name, seed, trials, sum(r["success"] for r in rows), fails, timings, rows)


def _run_on_ray(address: str, task: str, seed: int, chunks: list[list[int]], demonstration: bool,
                recording: str | None) -> list[Any]:
    try:
        import ray
    except ImportError as err:
        raise ModelNotFound("Ray is not installed: pip install 'manualbot[distributed]'") from err
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=None if address == "local" else address, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(_run_chunk)
        return list(ray.get([remote.remote(str(Path(task)), seed, c, demonstration, recording) for c in chunks]))
    finally:
        # Leave the process as we found it: a cluster connection we opened is closed again.
        if started_here:
            ray.shutdown()


__all__ = ["EvalResult", "evaluate"]
