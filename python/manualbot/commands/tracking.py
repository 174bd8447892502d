"""``manualbot track``, ``manualbot segment`` and ``manualbot synth-demo``."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from manualbot.commands.common import (
    add_human_demo, add_json, add_out, add_plot, add_rerun, add_seed, counter, float_range, input_file, int_range, log, odd_int,
    output_file, human_demo, print_json, progress_bar, rerun_target, status,
)
from manualbot.viz_rerun import record_demonstration

# Bare ``track --plot`` (the older switch) writes next to the CSV under this name.
TRACK_PLOT_DEFAULT = "<out>_3d.png"
MAX_WINDOW = 101
MAX_FRAMES = 1_000_000


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("track", help="track the glove in an RGB-D demonstration -> hand CSV",
                              description="Find the glove's three markers in every frame and write the hand "
                                          "trajectory (thesis Table 3.1 columns; mm and rad, the CSV's first line says so).")
    p.add_argument("demo", type=Path, help="recording: demonstration folder (demo.json + rgb/ or a video + depth/), "
                   ".npz, ROS 1 .bag, ROS 2 .db3/.mcap or bag folder")
    add_out(p, "hand trajectory CSV to write (thesis Table 3.1 columns, mm)", required=True)
    add_plot(p, f"also write the 3-D marker paths (thesis Fig. 3.7) to PATH; bare --plot: {TRACK_PLOT_DEFAULT}",
             const=TRACK_PLOT_DEFAULT)
    p.add_argument("--smoothing", choices=("moving-average", "savgol", "none"), default="moving-average",
                   help="smoothing of the marker paths (default moving-average)")
    p.add_argument("--window", type=odd_int(1, MAX_WINDOW), default=5,
                   help=f"smoothing window in frames, odd, 1..{MAX_WINDOW} (default 5; 1 = none)")
    p.add_argument("--no-background", action="store_true", help="no depth foreground mask (colour + geometry only)")
    p.add_argument("--color-topic", help="bags: colour sensor_msgs/Image topic (default: the only one)")
    p.add_argument("--depth-topic", help="bags: registered depth image topic (default: the only one)")
    p.add_argument("--info-topic", help="bags: CameraInfo topic (default: the colour camera's)")
    p.add_argument("--robot-frame", default="base_link", help="bags: /tf_static frame of the robot (camera pose)")
    p.add_argument("--camera-pose", type=Path, help="bags: JSON file with the 4x4 T_robot_camera (overrides /tf_static)")
    add_json(p, "the tracking summary (frames, gaps, errors against ground truth)")
    add_rerun(p, "the demonstration: its first RGB-D frame, every colour frame and the tracked hand (and the truth) over time")
    p.set_defaults(run=_track)

    s = subparsers.add_parser("segment", help="segment hand CSVs into reach/grasp/... and sub-actions",
                              description="Cut a hand trajectory at the finger-distance and mean-squared-velocity "
                                          "events (thesis 3.3); optionally label the segments by movement recognition "
                                          "against a library and learn one DMP per segment.")
    s.add_argument("csv", type=Path, nargs="+", help="hand trajectory CSV(s) from `manualbot track` (or thesis 8-D CSV); "
                   "several demonstrations of one task give one library (DTW-aligned, fit_many, weight spread)")
    add_json(s, "the segments")
    add_plot(s, "write the L / MSV figure (thesis Figs. 3.8, 3.9) to PATH")
    s.add_argument("--library", type=Path, metavar="PATH", help="label every segment by its nearest primitive in this "
                   "library (movement recognition by DMP weights; 'new' when none is near)")
    s.add_argument("--threshold", type=float_range(0.0, lo_open=True), help="recognition: distance above which a segment is a new movement")
    s.add_argument("--save-library", type=Path, metavar="PATH",
                   help="fit one DMP per segment (over all CSVs, SI units) and save the PrimitiveLibrary JSON to PATH")
    s.set_defaults(run=_segment)

    d = subparsers.add_parser("synth-demo", help="render a synthetic gloved-hand demonstration with ground truth",
                              description="Render a Kinect-like RGB-D demonstration of a task folder's 'demonstration' "
                                          "steps in MuJoCo, with the markers' ground truth and the segment labels.")
    d.add_argument("task", metavar="TASK", help="a task folder, or a shipped task's name")
    add_out(d, "output folder (or a .npz file)", required=True)
    add_seed(d, "seed of the clutter, the hand's variations and the noise")
    d.add_argument("--no-clutter", action="store_true", help="leave out the look-alike objects")
    d.add_argument("--no-noise", action="store_true", help="clean frames (no Kinect-like noise)")
    d.add_argument("--frames", type=int_range(1, MAX_FRAMES), help="render only the first N frames")
    add_human_demo(d)
    add_json(d, "a summary (frames, seconds, ground-truth segments)")
    d.set_defaults(run=_synth)


def _track(args: argparse.Namespace) -> int:
    from manualbot.tracking import GloveTracker, HandTrajectory, TrackerConfig
    from manualbot.tracking.formats import load_recording
    from manualbot.tracking.plots import marker_errors, plot_trajectory_3d
    from manualbot.tracking.recording_files import read_json_file

    output_file(args.out, "hand CSV")
    png = None
    if args.plot is not None:
        png = args.out.with_name(args.out.stem + "_3d.png") if str(args.plot) == TRACK_PLOT_DEFAULT else args.plot
        output_file(png, "PNG")
    rerun_target(args.rerun)
    pose = None if args.camera_pose is None else read_json_file(args.camera_pose)
    demo = load_recording(args.demo, color_topic=args.color_topic, depth_topic=args.depth_topic,
                          info_topic=args.info_topic, T_robot_camera=pose, robot_frame=args.robot_frame)
    if "camera_pose" in demo.meta and not args.json:
        print(f"camera pose: {demo.meta['camera_pose']}; {demo.meta['dropped_frames']} colour frames without depth dropped")
    cfg = TrackerConfig(smoothing=args.smoothing, smoothing_window=args.window)
    tracker = GloveTracker(demo.intrinsics, demo.T_robot_camera, config=cfg)
    t0 = time.perf_counter()
    with progress_bar(args, len(demo), "track", "frame") as bar:
        traj = tracker.track(demo, use_background=not args.no_background, progress=counter(bar))
    dt = time.perf_counter() - t0
    traj.to_csv(args.out)
    gaps = traj.gaps()
    truth = None
    err: dict[str, float] = {}
    if demo.truth is not None:
        truth = HandTrajectory(demo.t, demo.truth.B, demo.truth.I, demo.truth.T)
        err = marker_errors(traj, truth)
    if png is not None:
        plot_trajectory_3d(traj, png, truth)
    if args.rerun is not None:
        record_demonstration(args.rerun, demo, traj, truth)
    if args.json:
        print_json({"demo": str(args.demo), "csv": str(args.out), "plot": png, "frames": len(demo), "seconds": dt,
                    "interpolated": int(traj.interpolated.sum()), "lost": int((~traj.valid).sum()),
                    "gaps": [{"start": a, "end": b, "t_start_s": demo.t[a], "t_end_s": demo.t[b]} for a, b in gaps],
                    "against_truth": err or None})
        return 0
    print(f"{len(demo)} frames tracked in {dt:.2f} s ({len(demo) / dt:.0f} fps); "
          f"{int(traj.interpolated.sum())} interpolated, {int((~traj.valid).sum())} lost")
    for a, b in gaps:
        print(f"  gap: frames {a}..{b} ({demo.t[a]:.2f}-{demo.t[b]:.2f} s) - hand not found")
    if err:
        print("against ground truth: " + ", ".join(f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}"
                                                   for k, v in err.items()))
    print(f"wrote {args.out}")
    if png is not None:
        print(f"wrote {png}")
    if args.rerun is not None:
        print(f"wrote {args.rerun}")
    return 0


def _segment(args: argparse.Namespace) -> int:
    from manualbot.dmp import PrimitiveLibrary
    from manualbot.errors import InvalidInput
    from manualbot.movement_recognition import MovementRecognizer, RecognitionConfig
    from manualbot.multi_demo import learn_library_many
    from manualbot.segmentation import learn_library, segment_task
    from manualbot.tracking import HandTrajectory
    from manualbot.tracking.plots import plot_segmentation

    for path in args.csv:
        input_file(path, "hand CSV")
    for target, what in ((args.plot, "PNG"), (args.save_library, "library JSON")):
        if target is not None:
            output_file(target, what)
    if args.library is not None:
        input_file(args.library, "library JSON")
    if args.plot and len(args.csv) > 1:
        raise InvalidInput("--plot draws one demonstration: give one CSV")
    trajs = [HandTrajectory.from_csv(path) for path in args.csv]
    with progress_bar(args, None, "segment", "step") as bar:
        results = [segment_task(traj) for traj in trajs]
        recognizer = None
        if args.library:
            cfg = RecognitionConfig() if args.threshold is None else RecognitionConfig(threshold=args.threshold)
            recognizer = MovementRecognizer.from_library(PrimitiveLibrary.load(args.library), cfg)
        if args.plot:
            status(bar)(f"drawing {args.plot}")
            plot_segmentation(results[0], args.plot)
        lib = None
        if args.save_library:
            status(bar)("fitting the DMPs")
            lib = learn_library(trajs[0], results[0]) if len(trajs) == 1 else learn_library_many(trajs, results)
            lib.save(args.save_library)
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
        if len(outputs) == 1:  # one demonstration: its segments (and the library written)
            extra = {} if lib is None else {"library": str(args.save_library), "primitives": lib.labels}
            print_json({**outputs[0], **extra}, indent=1)
        else:  # several: one entry per CSV, in order
            print_json(outputs, indent=1)
        return 0
    if args.plot:
        print(f"wrote {args.plot}")
    if lib is not None:
        in_all = sum(lib.meta(k).get("n_demos", 1) == len(trajs) for k in lib.labels)
        print(f"wrote {args.save_library}: {len(lib)} DMPs from {len(trajs)} demonstration(s), {in_all} found in every one "
              f"({', '.join(lib.labels)})")
    return 0


def _synth(args: argparse.Namespace) -> int:
    from manualbot.sim.demonstrator import render_demo
    from manualbot.sim.human_motion import HumanStyle
    from manualbot.sim.trials import demo_placements
    from manualbot.task_folder import load_task

    human = human_demo(args)
    spec = load_task(args.task)
    layout = None if human is None else demo_placements(spec, args.seed, human.appliance_shift_m, human.appliance_yaw_deg)
    t0 = time.perf_counter()
    with progress_bar(args, args.frames, f"render {args.task}", "frame") as bar:
        demo = render_demo(spec, seed=args.seed, clutter=not args.no_clutter, noise=not args.no_noise,
                           max_frames=args.frames, progress=counter(bar), placements=layout,
                           style=None if human is None else HumanStyle.draw(args.seed))
        bar.set_postfix_str(f"writing {args.out}")
        log.info(f"writing {len(demo)} frames to {args.out}")
        demo.save(args.out)
    dt = time.perf_counter() - t0
    segments = [] if demo.truth is None else demo.truth.segments
    if args.json:
        print_json({"task": args.task, "seed": args.seed, "frames": len(demo), "seconds": dt, "out": str(args.out),
                    "segments": segments})
        return 0
    print(f"rendered {len(demo)} frames of '{args.task}' in {dt:.1f} s; wrote {args.out}")
    if segments:
        print("ground-truth segments: " + ", ".join(f"{s['label']} {s['start']}-{s['end']}" for s in segments))
    return 0
