"""``manualbot run TASK`` (the whole chain, once, with a report) and ``manualbot eval TASK``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from manualbot.execute import RunResult


def register(subparsers: argparse._SubParsersAction) -> None:
    register_demo(subparsers)
    from manualbot.execute import TASKS

    run = subparsers.add_parser(
        "run",
        help="run a task end to end in the simulation (manual -> plan, demonstration -> DMPs, perception, IK, execution)",
        description="Read the task's manual, learn from a synthetic demonstration, find the cup in the Kinect frame, "
        "execute the plan on the simulated LWA3 and verify the result. Exit code 0 when every check passes.",
    )
    run.add_argument("task", choices=sorted(TASKS), help="task to run")
    run.add_argument("--out", type=Path, help="report folder (plan.json, library.json, trajectory.csv, plots, strip.png, summary.json)")
    run.add_argument("--seed", type=int, default=0, help="seed of the cup pose, clutter, demonstration and noise (default 0)")
    run.add_argument("--no-demonstration", action="store_true", help="skip the demonstration (minimum-jerk motions instead of DMPs)")
    run.add_argument("--json", action="store_true", help="print summary.json to stdout")
    run.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    run.set_defaults(run=cmd_run)

    ev = subparsers.add_parser(
        "eval",
        help="success rate of a task over trials with the cup displaced up to +-10 cm and rotated at random",
        description="Learn once per worker process, then run TRIALS executions with random cup poses.",
    )
    ev.add_argument("task", choices=sorted(TASKS), help="task to evaluate")
    ev.add_argument("--trials", type=int, default=100, help="number of trials (default 100)")
    ev.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    ev.add_argument("--jobs", type=int, default=None, help="worker processes (default: CPU count)")
    ev.add_argument("--no-demonstration", action="store_true", help="skip the demonstration (minimum-jerk motions)")
    ev.add_argument("--ray", metavar="ADDRESS", help="run the worker chunks on Ray ('auto' = running cluster, 'local'); needs manualbot[distributed]")
    ev.add_argument("--json", action="store_true", help="print one JSON object (trials, successes, success_rate, failures, timings)")
    ev.add_argument("--per-trial", action="store_true", help="with --json: include every trial's result")
    ev.add_argument("--min-rate", type=float, default=0.95, help="exit code 0 when the success rate reaches this (default 0.95)")
    ev.set_defaults(run=cmd_eval)


def register_demo(subparsers: argparse._SubParsersAction) -> None:
    demo = subparsers.add_parser(
        "demo",
        help="the main job on embedded defaults: 'dispensing water' end to end in simulation, plus the DMP replay figures",
        description="Runs 'manualbot run dispensing-water' on the embedded manual, a rendered demonstration and "
        "the simulated scene, then learns and replays the embedded reach demonstration (thesis Fig. 3.11-3.13). "
        "Exit code 0 when the task succeeded.",
    )
    demo.add_argument("--out", type=Path, default=Path("manualbot-report"), help="report folder (default manualbot-report/)")
    demo.add_argument("--seed", type=int, default=0, help="seed of the cup placement and the demonstration (default 0)")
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
                   demonstration=not args.no_demonstration)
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
                  ray_address=args.ray)
    if args.json:
        print(to_json(ev.to_dict(with_results=args.per_trial), indent=None))
    else:
        print(f"{args.task}: {ev.successes}/{ev.trials} successes ({ev.success_rate * 100:.1f} %), "
              f"wall {ev.timings['wall']:.1f} s, median trial {ev.timings['trial_median']:.2f} s")
        for f in ev.failures:
            print(f"  trial {f['trial']} (seed {f['seed']}): {f['reason']}", file=sys.stdout)
    return 0 if ev.success_rate >= args.min_rate else 1
