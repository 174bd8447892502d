"""``manualbot learn`` (a demonstration CSV -> a primitive library) and ``manualbot demo``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from manualbot.dmp import DMP, PrimitiveLibrary, read_demonstration_csv


def register(subparsers: argparse._SubParsersAction) -> None:
    learn = subparsers.add_parser(
        "learn",
        help="learn a demonstration CSV as a DMP and save it in a primitive library (JSON)",
        description="Fit a DMP to a demonstration CSV whose header names the columns ('t' in seconds first).",
    )
    learn.add_argument("csv", type=Path, help="demonstration CSV (t first; e.g. the output of 'manualbot track')")
    learn.add_argument("-o", "--output", type=Path, required=True, help="library JSON to write (added to if it exists)")
    learn.add_argument("--label", default="demonstration", help="label of the primitive (default: demonstration)")
    learn.add_argument("--columns", help="comma-separated columns to learn (default: all but t and flags)")
    learn.add_argument("--n-basis", type=int, default=50, help="basis functions per dimension (default 50)")
    learn.add_argument("--formulation", choices=("pastor", "ijspeert"), default="pastor")
    learn.add_argument("--replace", action="store_true", help="replace a primitive of the same label")
    learn.add_argument("--json", action="store_true", help="print the result as JSON")
    learn.set_defaults(run=run_learn)

    demo = subparsers.add_parser(
        "demo",
        help="the main job on embedded defaults: learn and replay the embedded demonstration, write the report",
    )
    demo.add_argument("--out", type=Path, default=Path("manualbot-report"), help="report folder (default manualbot-report/)")
    demo.set_defaults(run=run_demo)


def run_learn(args: argparse.Namespace) -> int:
    columns = [c.strip() for c in args.columns.split(",")] if args.columns else None
    data = read_demonstration_csv(args.csv, columns)
    dmp = DMP(n_dims=data.Y.shape[1], n_basis=args.n_basis, formulation=args.formulation).fit(data.t, data.Y)
    library = PrimitiveLibrary.load(args.output) if args.output.exists() else PrimitiveLibrary()
    library.add(args.label, dmp, {"columns": data.columns, "units": data.units, "source": str(args.csv)}, replace=args.replace)
    library.save(args.output)
    result = {
        "library": str(args.output),
        "label": args.label,
        "columns": data.columns,
        "n_samples": len(data.t),
        "duration_s": dmp.tau,
        "reproduction_rmse": float(((dmp.rollout(dt=dmp.dt).y[: len(data.t)] - data.Y) ** 2).mean() ** 0.5)
        if abs(dmp.dt * (len(data.t) - 1) - dmp.tau) < 1e-9
        else None,
        "primitives": library.labels,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"learned {args.label!r}: {len(data.columns)} dimensions, {len(data.t)} samples, {dmp.tau:.3f} s -> {args.output}")
        print(f"library now holds: {', '.join(library.labels)}")
    return 0


def run_demo(args: argparse.Namespace) -> int:
    from manualbot.learn import learn_and_replay
    from manualbot.reference_motion import reach_demonstration

    demo = reach_demonstration()
    print(f"manualbot demo: learning the embedded reach demonstration ({len(demo.t)} samples, {demo.t[-1]:.1f} s, 8-D)")
    report = learn_and_replay(demo.t, demo.Y, demo.columns, args.out / "dmp", units=demo.units)
    mm = 1e3
    print(f"  fit                     {report.fit_ms:8.3f} ms")
    print(f"  reproduction RMSE       {report.reproduction_rmse * mm:8.4f} mm")
    print(f"  goal error              {report.goal_error * mm:8.4f} mm")
    for err in report.shifted_goal_errors:
        print(f"  moved-goal error        {err * mm:8.4f} mm")
    print(f"  1.5x slower, path RMSE  {report.slow_path_rmse * mm:8.4f} mm")
    print(f"  online goal change      {report.goal_change_error * mm:8.4f} mm from the new goal, "
          f"peak acceleration {report.goal_change_peak_acceleration_ratio:.2f}x the reproduction's")
    print(f"report written to {args.out / 'dmp'}/")
    for name, path in report.files.items():
        print(f"  {name:18s} {path}")
    return 0
