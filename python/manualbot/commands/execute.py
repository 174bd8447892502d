"""``manualbot run TASK`` (the whole chain, once, with a report), ``manualbot eval TASK`` and ``manualbot tasks``.

TASK is a task folder (a path) or the name of a shipped task (``manualbot tasks`` lists them).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from manualbot.execute import RunResult


def register(subparsers: argparse._SubParsersAction) -> None:
    register_demo(subparsers)
    tasks = subparsers.add_parser("tasks", help="list the shipped tasks (folders under the package's data/tasks)",
                                  description="Lists each shipped task with its folder and description; "
                                  "check a folder of your own with --check PATH.")
    tasks.add_argument("--check", type=Path, metavar="FOLDER", help="load and validate a task folder, print what it holds")
    tasks.add_argument("--json", action="store_true", help="print JSON")
    tasks.set_defaults(run=cmd_tasks)

    run = subparsers.add_parser(
        "run",
        help="run a task end to end in the simulation (manual -> plan, demonstration -> DMPs, perception, IK, execution)",
        description="Read the task folder's manual, learn from a demonstration, find the appliances and objects in the "
        "Kinect frame, execute the plan on the simulated LWA3 and verify the task's checks. Exit code 0 when every check passes.",
    )
    run.add_argument("task", metavar="TASK", help="a task folder, or a shipped task's name (see 'manualbot tasks')")
    run.add_argument("--out", type=Path, help="report folder (plan.json, library.json, trajectory.csv, plots, strip.png, summary.json)")
    run.add_argument("--seed", type=int, default=0, help="seed of the placements, clutter, demonstration and noise (default 0)")
    run.add_argument("--no-demonstration", action="store_true", help="skip the demonstration (minimum-jerk motions instead of DMPs)")
    run.add_argument("--demo", metavar="RECORDING", type=Path,
                     help="learn from this recorded demonstration (folder, .npz, video folder or ROS bag) instead of a rendered one")
    run.add_argument("--json", action="store_true", help="print summary.json to stdout")
    run.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    run.set_defaults(run=cmd_run)

    ev = subparsers.add_parser(
        "eval",
        help="success rate of a task over trials with its appliances and objects placed at random (the folder's ranges)",
        description="Learn once per worker process, then run TRIALS executions with random placements.",
    )
    ev.add_argument("task", metavar="TASK", help="a task folder, or a shipped task's name (see 'manualbot tasks')")
    ev.add_argument("--trials", type=_positive, default=100, help="number of trials (default 100)")
    ev.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    ev.add_argument("--jobs", type=_positive, default=None, help="worker processes (default: CPU count)")
    ev.add_argument("--no-demonstration", action="store_true", help="skip the demonstration (minimum-jerk motions)")
    ev.add_argument("--demo", metavar="RECORDING", type=Path, help="learn from this recorded demonstration instead of a rendered one")
    ev.add_argument("--ray", metavar="ADDRESS", help="run the worker chunks on Ray ('auto' = running cluster, 'local'); needs manualbot[distributed]")
    ev.add_argument("--json", action="store_true", help="print one JSON object (trials, successes, success_rate, failures, timings)")
    ev.add_argument("--per-trial", action="store_true", help="with --json: include every trial's result")
    ev.add_argument("--min-rate", type=float, default=0.95, help="exit code 0 when the success rate reaches this (default 0.95)")
    ev.set_defaults(run=cmd_eval)


def _positive(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def cmd_tasks(args: argparse.Namespace) -> int:
    from manualbot.execute import to_json
    from manualbot.task_folder import load_task, task_names

    specs = [load_task(args.check)] if args.check is not None else [load_task(n) for n in task_names()]
    rows = [{"name": t.name, "folder": str(t.folder), "description": t.description, "appliances": sorted(t.appliances),
             "parts": {n: p.kind for n, p in t.parts.items()}, "objects": sorted(t.objects), "checks": sorted(t.checks)}
            for t in specs]
    if args.json:
        print(to_json({"tasks": rows}))
        return 0
    for r in rows:
        print(f"{r['name']}: {r['description']}")
        print(f"  folder {r['folder']}")
        print(f"  parts {', '.join(f'{n} ({k})' for n, k in r['parts'].items()) or '-'}; objects {', '.join(r['objects']) or '-'}; "
              f"checks {', '.join(r['checks'])}")
    return 0


def register_demo(subparsers: argparse._SubParsersAction) -> None:
    demo = subparsers.add_parser(
        "demo",
        help="the main job on embedded defaults: 'dispensing water' end to end in simulation, plus the DMP replay figures",
        description="Runs 'manualbot run dispensing-water' on the embedded manual, a rendered demonstration and "
        "the simulated scene, then learns and replays the embedded reach demonstration (thesis Fig. 3.11-3.13). "
        "Exit code 0 when the task succeeded.",
    )
    demo.add_argument("--out", type=Path, default=Path("manualbot-report"), help="report folder (default manualbot-report/)")
    demo.add_argument("--seed", type=int, default=0, help="seed of the placements and the demonstration (default 0)")
    demo.set_defaults(run=cmd_demo)


def cmd_demo(args: argparse.Namespace) -> int:
    from manualbot.execute import print_progress, run_task
    from manualbot.learn import learn_and_replay
    from manualbot.reference_motion import reach_demonstration

    print("manualbot demo: 'dispensing water' from the thermos-pot manual and a demonstration, in simulation", file=sys.stderr)
    res = run_task("dispensing-water", seed=args.seed, out=args.out, progress=print_progress)
    print_run_result("dispensing-water", args.seed, res)

    reach = reach_demonstration()
    report = learn_and_replay(reach.t, reach.Y, reach.columns, args.out / "dmp", units=reach.units)
    mm = 1e3
    print(f"DMP replay of the embedded reach ({len(reach.t)} samples, 8-D): reproduction RMSE "
          f"{report.reproduction_rmse * mm:.4f} mm, moved goals reached within {max(report.shifted_goal_errors) * mm:.4f} mm, "
          f"online goal change {report.goal_change_error * mm:.3f} mm from the new goal at "
          f"{report.goal_change_peak_acceleration_ratio:.2f}x the peak acceleration")
    print(f"  figures: {args.out / 'dmp'}/")
    return 0 if res.success else 1


def cmd_run(args: argparse.Namespace) -> int:
    from manualbot.execute import print_progress, run_task, to_json

    res = run_task(args.task, seed=args.seed, out=args.out, progress=None if args.quiet else print_progress,
                   demonstration=not args.no_demonstration, recording=args.demo)
    if args.json:
        print(to_json(res.to_dict()))
    else:
        print_run_result(args.task, args.seed, res)
    return 0 if res.success else 1


def print_run_result(task: str, seed: int, res: RunResult) -> None:
    """The human-readable summary of one run: verdict, each check, stage timings, report folder."""
    print(f"{task} (seed {seed}): {'SUCCESS' if res.success else 'FAILED'}")
    for name, c in res.checks.items():
        print(f"  {'ok  ' if c.ok else 'FAIL'} {name}: {c.detail}")
    if res.failure:
        print(f"  reason: {res.failure}")
    print(f"  total {res.timings.get('total', 0.0):.1f} s; " + ", ".join(f"{s.name} {s.seconds:.2f}" for s in res.stages))
    if res.report_dir is not None:
        print(f"  report: {res.report_dir}")


def cmd_eval(args: argparse.Namespace) -> int:
    from manualbot.execute import evaluate, print_progress, to_json

    ev = evaluate(args.task, trials=args.trials, seed=args.seed, jobs=args.jobs,
                  progress=None if args.json else print_progress, demonstration=not args.no_demonstration,
                  ray_address=args.ray, recording=args.demo)
    if args.json:
        print(to_json(ev.to_dict(with_results=args.per_trial), indent=None))
    else:
        print(f"{args.task}: {ev.successes}/{ev.trials} successes ({ev.success_rate * 100:.1f} %), "
              f"wall {ev.timings['wall']:.1f} s, median trial {ev.timings['trial_median']:.2f} s")
        for f in ev.failures:
            print(f"  trial {f['trial']} (seed {f['seed']}): {f['reason']}", file=sys.stdout)
    return 0 if ev.success_rate >= args.min_rate else 1
