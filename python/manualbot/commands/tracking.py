"""``manualbot track``, ``manualbot segment`` and ``manualbot synth-demo``."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("track", help="track the glove in an RGB-D demonstration -> hand CSV")
    p.add_argument("demo", type=Path, help="recording: demonstration folder (demo.json + rgb/ or a video + depth/), "
                   ".npz, ROS 1 .bag, ROS 2 .db3/.mcap or bag folder")
    p.add_argument("-o", "--output", type=Path, required=True, help="hand trajectory CSV (thesis Table 3.1 columns)")
    p.add_argument("--plot", action="store_true", help="also write <output>_3d.png (thesis Fig. 3.7)")
    p.add_argument("--smoothing", choices=("moving-average", "savgol", "none"), default="moving-average")
    p.add_argument("--window", type=int, default=5, help="smoothing window [frames] (odd)")
    p.add_argument("--no-background", action="store_true", help="no depth foreground mask (colour + geometry only)")
    p.add_argument("--color-topic", help="bags: colour sensor_msgs/Image topic (default: the only one)")
    p.add_argument("--depth-topic", help="bags: registered depth image topic (default: the only one)")
    p.add_argument("--info-topic", help="bags: CameraInfo topic (default: the colour camera's)")
    p.add_argument("--robot-frame", default="base_link", help="bags: /tf_static frame of the robot (camera pose)")
    p.add_argument("--camera-pose", type=Path, help="bags: JSON file with the 4x4 T_robot_camera (overrides /tf_static)")
    p.set_defaults(run=_track)

    s = subparsers.add_parser("segment", help="segment a hand CSV into reach/grasp/... and sub-actions")
    s.add_argument("csv", type=Path, nargs="+", help="hand trajectory CSV(s) from `manualbot track` (or thesis 8-D CSV); "
                   "several demonstrations of one task give one library (DTW-aligned, fit_many, weight spread)")
    s.add_argument("--json", action="store_true", help="print the segments as JSON")
    s.add_argument("--plot", type=Path, help="write the L / MSV figure (thesis Figs. 3.8, 3.9) here")
    s.add_argument("--library", type=Path, help="label every segment by its nearest primitive in this library "
                   "(movement recognition by DMP weights; 'new' when none is near)")
    s.add_argument("--threshold", type=float, help="recognition: distance above which a segment is a new movement")
    s.add_argument("--save-library", type=Path, help="fit one DMP per segment (over all CSVs) and save the PrimitiveLibrary here")
    s.set_defaults(run=_segment)

    d = subparsers.add_parser("synth-demo", help="render a synthetic gloved-hand demonstration with ground truth")
    d.add_argument("task", metavar="TASK", help="a task folder, or a shipped task's name (its 'demonstration' steps are performed)")
    d.add_argument("-o", "--output", type=Path, required=True, help="output folder (or a .npz file)")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--no-clutter", action="store_true", help="leave out the look-alike objects")
    d.add_argument("--no-noise", action="store_true", help="clean frames (no Kinect-like noise)")
    d.add_argument("--frames", type=int, help="render only the first N frames")
    d.set_defaults(run=_synth)


def _track(args: argparse.Namespace) -> int:
    from manualbot.tracking import GloveTracker, HandTrajectory, TrackerConfig
    from manualbot.tracking.formats import load_recording
    from manualbot.tracking.plots import marker_errors, plot_trajectory_3d
    from manualbot.tracking.recording_files import read_json_file

    pose = None if args.camera_pose is None else read_json_file(args.camera_pose)
    demo = load_recording(args.demo, color_topic=args.color_topic, depth_topic=args.depth_topic,
                          info_topic=args.info_topic, T_robot_camera=pose, robot_frame=args.robot_frame)
    if "camera_pose" in demo.meta:
        print(f"camera pose: {demo.meta['camera_pose']}; {demo.meta['dropped_frames']} colour frames without depth dropped")
    cfg = TrackerConfig(smoothing=args.smoothing, smoothing_window=args.window)
    tracker = GloveTracker(demo.intrinsics, demo.T_robot_camera, config=cfg)
    t0 = time.perf_counter()
    traj = tracker.track(demo, use_background=not args.no_background)
    dt = time.perf_counter() - t0
    traj.to_csv(args.output)
    gaps = traj.gaps()
    print(f"{len(demo)} frames tracked in {dt:.2f} s ({len(demo) / dt:.0f} fps); "
          f"{int(traj.interpolated.sum())} interpolated, {int((~traj.valid).sum())} lost")
    for a, b in gaps:
        print(f"  gap: frames {a}..{b} ({demo.t[a]:.2f}-{demo.t[b]:.2f} s) - hand not found")
    truth = None
    if demo.truth is not None:
        truth = HandTrajectory(demo.t, demo.truth.B, demo.truth.I, demo.truth.T)
        err = marker_errors(traj, truth)
        print("against ground truth: " + ", ".join(f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}"
                                                   for k, v in err.items()))
    print(f"wrote {args.output}")
    if args.plot:
        png = args.output.with_name(args.output.stem + "_3d.png")
        plot_trajectory_3d(traj, png, truth)
        print(f"wrote {png}")
    return 0


def _segment(args: argparse.Namespace) -> int:
    from manualbot.dmp import PrimitiveLibrary
    from manualbot.errors import InvalidInput
    from manualbot.movement_recognition import MovementRecognizer, RecognitionConfig
    from manualbot.multi_demo import learn_library_many
    from manualbot.segmentation import learn_library, segment_task
    from manualbot.tracking import HandTrajectory
    from manualbot.tracking.plots import plot_segmentation

    if args.plot and len(args.csv) > 1:
        raise InvalidInput("--plot draws one demonstration: give one CSV")
    trajs = [HandTrajectory.from_csv(path) for path in args.csv]
    results = [segment_task(traj) for traj in trajs]
    recognizer = None
    if args.library:
        cfg = RecognitionConfig() if args.threshold is None else RecognitionConfig(threshold=args.threshold)
        recognizer = MovementRecognizer.from_library(PrimitiveLibrary.load(args.library), cfg)
    outputs = []
    for path, traj, result in zip(args.csv, trajs, results, strict=True):
        recognized = None if recognizer is None else recognizer.recognize_segments(traj, result)
        if args.json:
            out = result.to_dict()
            if recognized is not None:
                out["recognized"] = [r.to_dict() for r in recognized]
            outputs.append(out)
            continue
        if len(args.csv) > 1:
            print(f"== {path}")
        head = f"{'#':>2} {'segment':<10} {'frames':>11} {'time [s]':>13}  sub-action"
        print(head + ("  recognized (nearest primitive, distance)" if recognized else ""))
        for k, s in enumerate(result.segments):
            line = f"{k:>2} {s.label:<10} {s.start:>5}-{s.end:<5} {traj.t[s.start]:>6.2f}-{traj.t[s.end]:<6.2f}  {s.sub_action or '-':<10}"
            if recognized is not None:
                r = recognized[k]
                line += f"  {r.label or 'NEW':<9} ({r.nearest}, {r.distance:.2f})"
            print(line.rstrip())
        print("sub-actions: " + ", ".join(f"{a.label} ({'+'.join(x.label for x in a.segments)})" for a in result.sub_actions))
        for a, b in result.gaps:
            print(f"note: frames {a}..{b} had no hand and were interpolated for segmentation")
    if args.json:
        print(json.dumps(outputs[0] if len(outputs) == 1 else outputs, indent=1))
    if args.plot:
        plot_segmentation(results[0], args.plot)
        if not args.json:
            print(f"wrote {args.plot}")
    if args.save_library:
        lib = learn_library(trajs[0], results[0]) if len(trajs) == 1 else learn_library_many(trajs, results)
        lib.save(args.save_library)
        if not args.json:
            in_all = sum(lib.meta(k).get("n_demos", 1) == len(trajs) for k in lib.labels)
            print(f"wrote {args.save_library} ({len(lib)} DMPs from {len(trajs)} demonstration(s); "
                  f"{in_all} of them found in every demonstration)")
    return 0


def _synth(args: argparse.Namespace) -> int:
    from manualbot.sim.demonstrator import render_demo

    t0 = time.perf_counter()
    demo = render_demo(args.task, seed=args.seed, clutter=not args.no_clutter, noise=not args.no_noise,
                       max_frames=args.frames)
    dt = time.perf_counter() - t0
    demo.save(args.output)
    print(f"rendered {len(demo)} frames of '{args.task}' in {dt:.1f} s; wrote {args.output}")
    if demo.truth is not None:
        print("ground-truth segments: " + ", ".join(f"{s['label']} {s['start']}-{s['end']}" for s in demo.truth.segments))
    return 0
