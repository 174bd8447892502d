"""``manualbot learn``: a demonstration CSV -> a primitive library (JSON)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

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


def reproduction_rmse(dmp: DMP, t: np.ndarray, Y: np.ndarray) -> float:
    """RMSE over all dimensions of the replay against the demonstration, at its time stamps."""
    replay = dmp.rollout(dt=float(np.min(np.diff(t))) / 4)
    on_demo = np.column_stack([np.interp(t - t[0], replay.t, replay.y[:, j]) for j in range(Y.shape[1])])
    return float(np.sqrt(np.mean((on_demo - Y) ** 2)))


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
        "reproduction_rmse": reproduction_rmse(dmp, data.t, data.Y),
        "primitives": library.labels,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"learned {args.label!r}: {len(data.columns)} dimensions, {len(data.t)} samples, {dmp.tau:.3f} s, "
              f"reproduction RMSE {result['reproduction_rmse']:.3g} (file units) -> {args.output}")
        print(f"library now holds: {', '.join(library.labels)}")
    return 0
