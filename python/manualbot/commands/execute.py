"""``manualbot run TASK`` (the whole chain, once, with a report), ``manualbot eval TASK`` and ``manualbot tasks``.

TASK is a task folder (a path) or the name of a shipped task (``manualbot tasks`` lists them).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from manualbot.commands.common import (
    add_human_demo, add_json, add_out, add_rerun, add_seed, connect_ray, fraction, human_demo, int_range, print_json, progress_bar,
    rerun_target, status,
)

if TYPE_CHECKING:
    from manualbot.sim.trials import RunResult


MAX_TRIALS = 1_000_000
MAX_JOBS = 1024
MAX_DEMOS = 100  # as manualbot.multi_demo.MAX_DEMOS (not imported here: the CLI starts without numpy)


def register(subparsers: argparse._SubParsersAction) -> None:
    register_demo(subparsers)
    tasks = subparsers.add_parser("tasks", help="list the shipped tasks (folders under the package's data/tasks)",
                                  description="Lists each shipped task with its folder and description; "
                                  "check a folder of your own with --check PATH.")
    tasks.add_argument("--check", type=Path, metavar="FOLDER", help="load and validate a task folder, print what it holds")
    add_json(tasks, "each task's folder, description, appliances, parts with their kinds, objects and checks")
    tasks.set_defaults(run=cmd_tasks)

    run = subparsers.add_parser(
        "run",
        help="run a task end to end in the simulation (manual -> plan, demonstration -> DMPs, perception, IK, execution)",
        description="Read the task folder's manual, learn from a demonstration, find the appliances and objects in the "
        "Kinect frame, execute the plan on the simulated LWA3 and verify the task's checks. Exit code 0 when every check passes.",
    )
    run.add_argument("task", metavar="TASK", help="a task folder, or a shipped task's name (see 'manualbot tasks')")
    add_out(run, "report folder (plan.json, library.json, trajectory.csv, plots, strip.png, summary.json)")
    add_seed(run, "seed of the placements, clutter, demonstration and noise")
    run.add_argument("--no-demonstration", action="store_true", help="skip the demonstration (minimum-jerk motions instead of DMPs)")
    add_demos(run, "learn from this recorded demonstration (folder, .npz, video folder or ROS bag) instead of a rendered one")
    add_human_demo(run)
    run.add_argument("--push", metavar="OBJECT", help="the world pushes this object 3-8 cm while the arm is on its way to it")
    add_json(run, "summary.json")
    add_rerun(run, "the run: camera frame, cloud, clusters, detections, hand path, planned TCP paths, arm and joints over time")
    run.set_defaults(run=cmd_run)

    ev = subparsers.add_parser(
        "eval",
        help="success rate of a task over trials with its appliances and objects placed at random (the folder's ranges)",
        description="Learn once per worker process, then run TRIALS executions with random placements.",
    )
    ev.add_argument("task", metavar="TASK", nargs="?", help="a task folder, or a shipped task's name (see 'manualbot tasks')")
    ev.add_argument("--all", action="store_true", help="evaluate every shipped task: a table row per task, written with a bar "
                    "chart (suite.json, suite.png) into the report folder")
    add_out(ev, "with --all: the report folder (default manualbot-suite/)")
    ev.add_argument("--trials", type=int_range(1, MAX_TRIALS), default=100, help=f"number of trials, 1..{MAX_TRIALS} (default 100)")
    add_seed(ev, "base seed; trial i uses seed*100003 + i + 1")
    ev.add_argument("--jobs", type=int_range(1, MAX_JOBS), default=None,
                    help=f"worker processes, 1..{MAX_JOBS} (default: CPU count, {os.cpu_count() or 1} here)")
    ev.add_argument("--no-demonstration", action="store_true", help="skip the demonstration (minimum-jerk motions)")
    add_demos(ev, "learn from this recorded demonstration instead of a rendered one")
    add_human_demo(ev)
    ev.add_argument("--push", metavar="OBJECT", help="in every trial the world pushes this object 3-8 cm while the arm is on its way")
    ev.add_argument("--ray", metavar="ADDRESS",
                    help="run the worker chunks on Ray: 'local' starts one on this machine, 'auto' or HOST:PORT joins "
                         "a running cluster (an unreachable one is an error); needs manualbot[distributed]")
    add_json(ev, "trials, successes, success_rate, failures and timings")
    ev.add_argument("--per-trial", action="store_true", help="with --json: include every trial's result")
    ev.add_argument("--min-rate", type=fraction, default=0.95, help="exit code 0 when the success rate reaches this, 0..1 (default 0.95)")
    ev.set_defaults(run=cmd_eval)


def add_demos(p: argparse.ArgumentParser, recording_help: str) -> None:
    """``--demo RECORDING`` (repeatable) and ``--demos N``: what a run learns from."""
    p.add_argument("--demo", metavar="RECORDING", type=Path, action="append",
                   help=recording_help + "; give it several times to learn from several recordings of the task")
    p.add_argument("--demos", type=int_range(1, MAX_DEMOS), default=None, metavar="N",
                   help=f"learn from N demonstrations, 1..{MAX_DEMOS} (default 1, or as many as --demo gives): the "
                        "demonstrator performs the task N times (with --human-demo each time in its own style and layout); "
                        "segments are aligned across them and each motion is fitted on all")


def cmd_tasks(args: argparse.Namespace) -> int:
    from manualbot.task_folder import load_task, task_names

    specs = [load_task(args.check)] if args.check is not None else [load_task(n) for n in task_names()]
    rows = [{"name": t.name, "folder": str(t.folder), "description": t.description, "appliances": sorted(t.appliances),
             "parts": {n: p.kind for n, p in t.parts.items()}, "objects": sorted(t.objects), "checks": sorted(t.checks)}
            for t in specs]
    if args.json:
        print_json({"tasks": rows})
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
    add_out(demo, "report folder (default manualbot-report/)", default=Path("manualbot-report"))
    add_seed(demo, "seed of the placements and the demonstration")
    add_json(demo, "the run's summary and the DMP replay errors")
    add_rerun(demo, "the run (as for 'manualbot run --rerun')")
    demo.set_defaults(run=cmd_demo)


def cmd_demo(args: argparse.Namespace) -> int:
    from manualbot.sim.trials import run_task
    from manualbot.learn import learn_and_replay
    from manualbot.reference_motion import reach_demonstration

    if not args.json:
        print("manualbot demo: 'dispensing water' from the thermos-pot manual and a demonstration, in simulation", file=sys.stderr)
    with progress_bar(args, None, "demo", "step") as bar:
        res = run_task("dispensing-water", seed=args.seed, out=args.out, progress=status(bar), rerun=rerun_target(args.rerun))
        reach = reach_demonstration()
        status(bar)("DMP replay of the embedded reach")
        report = learn_and_replay(reach.t, reach.Y, reach.columns, args.out / "dmp", units=reach.units)
    mm = 1e3
    if args.json:
        print_json({"run": res.to_dict(), "dmp": {
            "samples": len(reach.t), "reproduction_rmse_mm": report.reproduction_rmse * mm,
            "shifted_goal_error_max_mm": max(report.shifted_goal_errors) * mm,
            "goal_change_error_mm": report.goal_change_error * mm,
            "goal_change_peak_acceleration_ratio": report.goal_change_peak_acceleration_ratio,
            "figures": str(args.out / "dmp")}})
        return 0 if res.success else 1
    print_run_result("dispensing-water", args.seed, res)
    if args.rerun is not None:
        print(f"  rerun recording: {args.rerun}")
    print(f"DMP replay of the embedded reach ({len(reach.t)} samples, 8-D): reproduction RMSE "
          f"{report.reproduction_rmse * mm:.4f} mm, moved goals reached within {max(report.shifted_goal_errors) * mm:.4f} mm, "
          f"online goal change {report.goal_change_error * mm:.3f} mm from the new goal at "
          f"{report.goal_change_peak_acceleration_ratio:.2f}x the peak acceleration")
    print(f"  figures: {args.out / 'dmp'}/")
    return 0 if res.success else 1


def cmd_run(args: argparse.Namespace) -> int:
    from manualbot.sim.trials import run_task

    rerun = rerun_target(args.rerun)
    with progress_bar(args, None, args.task, "step") as bar:
        res = run_task(args.task, seed=args.seed, out=args.out, progress=status(bar),
                       demonstration=not args.no_demonstration, recording=args.demo, rerun=rerun, human=human_demo(args),
                       push=args.push, demos=args.demos)
    if args.json:
        print_json(res.to_dict(), indent=2)
    else:
        print_run_result(args.task, args.seed, res)
        if rerun is not None:
            print(f"  rerun recording: {rerun}")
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
    from manualbot.errors import InvalidInput
    from manualbot.sim.trials import evaluate

    if args.all == (args.task is not None):
        raise InvalidInput("name one TASK or give --all (every shipped task), not both and not neither")
    if args.all:
        return cmd_eval_all(args)
    if args.out is not None:
        raise InvalidInput("--out is for --all (a single task's evaluation prints its result; use --json)")
    ray = connect_ray(args.ray) if args.ray is not None else None
    try:
        with progress_bar(args, None, f"eval {args.task}", "step") as bar:
            ev = evaluate(args.task, trials=args.trials, seed=args.seed, jobs=args.jobs, progress=status(bar),
                          demonstration=not args.no_demonstration, ray_address=args.ray, recording=args.demo,
                          human=human_demo(args), push=args.push, demos=args.demos)
    finally:
        if ray is not None:
            ray.shutdown()
    if args.json:
        print_json(ev.to_dict(with_results=args.per_trial))
    else:
        print(f"{args.task}: {ev.successes}/{ev.trials} successes ({ev.success_rate * 100:.1f} %), "
              f"wall {ev.timings['wall']:.1f} s, median trial {ev.timings['trial_median']:.2f} s")
        for f in ev.failures:
            print(f"  trial {f['trial']} (seed {f['seed']}): {f['reason']}")
    return 0 if ev.success_rate >= args.min_rate else 1


def cmd_eval_all(args: argparse.Namespace) -> int:
    """``manualbot eval --all``: every shipped task, a table row each, suite.json + suite.png."""
    from manualbot.sim.suite import evaluate_suite, suite_dict, suite_table, write_suite_report

    from manualbot.errors import InvalidInput

    if args.demo is not None or args.demos is not None:
        raise InvalidInput("--demo/--demos are for one task; --all renders each task's own demonstration")
    out = args.out or Path("manualbot-suite")
    ray = connect_ray(args.ray) if args.ray is not None else None
    settings = {"trials": args.trials, "seed": args.seed, "jobs": args.jobs, "demonstration": not args.no_demonstration,
                "ray": args.ray}
    try:
        with progress_bar(args, None, "eval --all", "step") as bar:
            rows = evaluate_suite(None, trials=args.trials, seed=args.seed, jobs=args.jobs, progress=status(bar),
                                  demonstration=not args.no_demonstration, ray_address=args.ray)
    finally:
        if ray is not None:
            ray.shutdown()
    paths = write_suite_report(out, rows, settings, bar=args.min_rate)
    if args.json:
        print_json({**suite_dict(rows, settings), "report": {k: str(v) for k, v in paths.items()}})
    else:
        print(suite_table(rows))
        print(f"report: {paths['json']}, {paths['chart']}")
    return 0 if all(r.success_rate >= args.min_rate for r in rows) else 1
