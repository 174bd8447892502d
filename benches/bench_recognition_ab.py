"""Recognition before/after a change, measured in the same run: two Python trees (each a
``python/`` folder with its own ``manualbot/_core*.so``) time the same work in turns.

    python benches/bench_recognition_ab.py --before /tmp/old/python [--after python] [--rounds 3]

Per round and tree, a fresh process builds the database of the four standard objects
(``--views`` each, seconds per view), then over ``--frames`` synthetic Kinect frames of 4 objects
(the frames of ``bench_recognition.py``) times, median per frame: the **frame pipeline**
(``segment_frame``), **matching + pose** of the
segmented clusters (``recognize_frame``), its CPU time on one thread (``parallel=False``, the
least of 5 runs: nearly load-independent), and the **whole frame** (``recognize``: segmentation + recognition; also its
CPU time on one thread). Trees
alternate so both see the same machine load. Prints a table of medians over rounds with the
ratio after/before (< 1: faster) and, last, one JSON line; exits 1 if the labels differ.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

BENCHES = Path(__file__).resolve().parent


def worker(views: int, n_frames: int) -> dict:
    """Times one tree (the one on ``sys.path``); returns medians in ms and the labels found."""
    sys.path.insert(0, str(BENCHES))
    from bench_recognition import frame_times, frames

    from manualbot.perception import meshes as M
    from manualbot.perception.database import build_database

    t0 = time.perf_counter()
    db = build_database(M.standard_objects(), views=views, min_elevation=0.0)
    out = {"db_build_per_view_ms": (time.perf_counter() - t0) / len(db) * 1e3}
    db.recognizer()
    per_frame = [frame_times(db, pts, cpu_reps=5) for pts, _ in frames(n_frames)]
    for key, name in (("segment", "frame_pipeline_ms"), ("match", "match_pose_frame_ms"), ("match_cpu", "match_pose_cpu_one_thread_ms"), ("whole", "whole_frame_ms"),
                      ("whole_cpu", "whole_frame_cpu_one_thread_ms")):
        out[name] = statistics.median(f[3][key] for f in per_frame) * 1e3
    return {**out, "labels": [[d.label for d in f[1]] for f in per_frame]}


def run(tree: Path, views: int, n_frames: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, __file__, "--worker", "--views", str(views), "--frames", str(n_frames)],
                         env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--before", type=Path, help="the python/ folder of the version before")
    ap.add_argument("--after", type=Path, default=BENCHES.parent / "python", help="the python/ folder after (default: this tree)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--views", type=int, default=20, help="views per object (default 20)")
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(worker(args.views, args.frames)))
        return 0
    if args.before is None:
        ap.error("--before is required")
    got: dict[str, list[dict]] = {"before": [], "after": []}
    for _ in range(args.rounds):
        for name, tree in (("before", args.before), ("after", args.after)):
            got[name].append(run(tree.resolve(), args.views, args.frames))
    same = got["before"][0]["labels"] == got["after"][0]["labels"]
    keys = [k for k in got["before"][0] if k != "labels"]
    res = {}
    print(f"{'median over ' + str(args.rounds) + ' rounds':<32} {'before':>10} {'after':>10} {'after/before':>13}")
    for k in keys:
        b, a = (statistics.median(r[k] for r in got[n]) for n in ("before", "after"))
        res[k] = {"before": round(b, 3), "after": round(a, 3), "ratio": round(a / b, 3)}
        print(f"{k:<32} {b:>10.2f} {a:>10.2f} {a / b:>13.3f}")
    print(f"labels identical: {same}")
    print(json.dumps({**res, "labels_identical": same}))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
