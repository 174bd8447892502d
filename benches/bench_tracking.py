"""Glove tracker speed and accuracy on 640x480 RGB-D frames, one core, against a colour-only
OpenCV tracker in the thesis's style measured in the same run.

    python benches/bench_tracking.py [--quick] [--seed 0]

Frames: a synthetic 'dispensing water' demonstration rendered in the simulation's kitchen scene
(look-alike red/blue/yellow clutter, Kinect-like noise; rendering is not timed). Rows:

* ``manualbot track_frame (ROI)``: the whole per-frame pipeline as ``GloveTracker.track`` runs it
  (region of interest around the previous detection, HSV thresholds, depth foreground mask,
  opening, connected components, robust depth, sphere correction, deprojection, geometric check,
  gating, camera -> robot transform);
* ``manualbot track_frame (full)``: the same on the whole image (re-acquisition after a loss);
* ``manualbot track()``: the whole demonstration including the background model, gap
  interpolation and smoothing, per frame;
* ``colour-only OpenCV``: the thesis's first tracker: per colour the largest HSV blob of the
  whole image, median depth, deprojection (no depth mask, no geometry, no gating).

Errors are 3-D marker errors against ground truth. Prints a table; the last line is one JSON
object with medians and ratios.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import cv2
import numpy as np

from manualbot.tracking import Demonstration, GloveTracker, default_colors
from manualbot.sim.demonstrator import render_demo


def colour_only_frame(rgb: np.ndarray, depth: np.ndarray, demo: Demonstration,
                      colors: dict) -> dict[str, np.ndarray | None]:  # type: ignore[type-arg]
    """The peer: largest blob per colour over the whole frame, median depth, deprojection."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    intr = demo.intrinsics
    R, t = demo.T_robot_camera[:3, :3], demo.T_robot_camera[:3, 3]
    out: dict[str, np.ndarray | None] = {}
    for name in "BIT":
        mask = colors[name].mask(hsv)
        # (same labelling algorithm as manualbot's, so the speed ratio compares pipelines)
        n, labels, stats, cents = cv2.connectedComponentsWithStatsWithAlgorithm(mask, 8, cv2.CV_32S, cv2.CCL_GRANA)
        if n < 2:
            out[name] = None
            continue
        k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        x, y, w, h = stats[k, :4]
        d = depth[y:y + h, x:x + w][labels[y:y + h, x:x + w] == k]
        d = d[d > 0]
        if d.size == 0:
            out[name] = None
            continue
        z = float(np.median(d)) * 1e-3
        p = intr.deproject(cents[k, 0], cents[k, 1], z)
        out[name] = R @ p + t
    return out


def _err(found: dict[str, np.ndarray | None], demo: Demonstration, k: int) -> float:
    if any(found[m] is None for m in "BIT"):
        return float("nan")
    return float(np.median([np.linalg.norm(found[m] - getattr(demo.truth, m)[k]) for m in "BIT"]))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="120 frames, fewer repeats")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cv2.setNumThreads(1)  # one core
    t0 = time.perf_counter()
    demo = render_demo("dispensing-water", seed=args.seed, max_frames=120 if args.quick else None)
    print(f"rendered {len(demo)} frames ({demo.intrinsics.width}x{demo.intrinsics.height}) in "
          f"{time.perf_counter() - t0:.1f} s", file=sys.stderr)
    n = len(demo)
    repeats = 2 if args.quick else 5
    tracker = GloveTracker(demo.intrinsics, demo.T_robot_camera)
    bg = tracker.background_model(demo.depth)

    # steady state: each frame with the previous frame's detection as prior (what track() does)
    priors = [None] * n
    prev = None
    for k in range(n):
        mk = tracker.track_frame(demo.rgb[k], demo.depth[k], bg, prev)
        priors[k] = prev
        prev = mk if mk.found else prev
    roi_times, full_times, roi_err, peer_times, peer_err = [], [], [], [], []
    colors = default_colors()
    for _ in range(repeats):
        for k in range(n):
            a = time.perf_counter()
            mk = tracker.track_frame(demo.rgb[k], demo.depth[k], bg, priors[k])
            roi_times.append(time.perf_counter() - a)
            roi_err.append(_err({m: getattr(mk, m) for m in "BIT"}, demo, k))
            a = time.perf_counter()
            tracker.track_frame(demo.rgb[k], demo.depth[k], bg, None)
            full_times.append(time.perf_counter() - a)
            a = time.perf_counter()
            found = colour_only_frame(demo.rgb[k], demo.depth[k], demo, colors)
            peer_times.append(time.perf_counter() - a)
            peer_err.append(_err(found, demo, k))
    whole = []
    for _ in range(repeats):
        a = time.perf_counter()
        traj = tracker.track(demo)
        whole.append((time.perf_counter() - a) / n)
    err_track = np.median(np.stack([np.linalg.norm(getattr(traj, m) - getattr(demo.truth, m), axis=1) for m in "BIT"]), axis=0)

    def stats(times: list[float], errs: np.ndarray) -> dict[str, float]:
        med = statistics.median(times)
        e = np.asarray(errs, float)
        return {"median_ms": med * 1e3, "fps": 1.0 / med, "median_err_mm": float(np.nanmedian(e) * 1e3),
                "frames_err_over_5cm_pct": float(100 * np.mean(~(e < 0.05))), "lost_pct": float(100 * np.mean(np.isnan(e)))}

    rows = {
        "manualbot track_frame (ROI)": stats(roi_times, np.array(roi_err[:n])),
        "manualbot track_frame (full)": stats(full_times, np.array(roi_err[:n])),
        "manualbot track()": stats(whole, err_track),
        "colour-only OpenCV (peer)": stats(peer_times, np.array(peer_err[:n])),
    }
    rows["manualbot track_frame (full)"].update({k: float("nan") for k in ("median_err_mm", "frames_err_over_5cm_pct", "lost_pct")})
    print(f"{'pipeline (640x480, 1 core)':<30} {'ms/frame':>9} {'fps':>7} {'median err mm':>14} {'>5 cm %':>8} {'lost %':>7}")
    for name, r in rows.items():
        print(f"{name:<30} {r['median_ms']:>9.3f} {r['fps']:>7.0f} {r['median_err_mm']:>14.2f} "
              f"{r['frames_err_over_5cm_pct']:>8.1f} {r['lost_pct']:>7.1f}")
    peer = rows["colour-only OpenCV (peer)"]
    ours = rows["manualbot track()"]
    summary = {
        "bench": "tracking", "frames": n, "width": demo.intrinsics.width, "height": demo.intrinsics.height,
        "threads": 1,
        "median_ms": {k: round(v["median_ms"], 4) for k, v in rows.items()},
        "fps": {k: round(v["fps"], 1) for k, v in rows.items()},
        "median_err_mm": {"manualbot": round(ours["median_err_mm"], 3), "colour_only": round(peer["median_err_mm"], 3)},
        "frames_err_over_5cm_pct": {"manualbot": round(ours["frames_err_over_5cm_pct"], 2),
                                    "colour_only": round(peer["frames_err_over_5cm_pct"], 2)},
        "ratio_fps_track_vs_colour_only": round(ours["fps"] / peer["fps"], 3),
        "ratio_fps_roi_vs_colour_only": round(rows["manualbot track_frame (ROI)"]["fps"] / peer["fps"], 3),
        "ratio_err_colour_only_vs_manualbot": round(peer["median_err_mm"] / ours["median_err_mm"], 1),
        "target_fps": 300, "meets_target": bool(ours["fps"] >= 300),
    }
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
