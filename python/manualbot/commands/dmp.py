"""``manualbot learn``: a demonstration CSV -> a primitive library (JSON).

A manualbot hand CSV (``manualbot track``; mm in the file, its first line says so) is converted to
metres on read, so the library holds SI units like ``manualbot segment --library``. Other CSVs are
learned in their own units; a column states its unit with a suffix (``x_m``, ``angle_rad``,
``x[mm]``), and the reproduction RMSE is printed per unit.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np

from manualbot.commands.common import add_json, add_out, input_file, int_range, output_file, print_json
from manualbot.dmp import DMP, PrimitiveLibrary, read_demonstration_csv
from manualbot.tracking.hand import hand_csv_to_si, is_hand_csv

# Basis functions per dimension the CLI accepts (the library checks its own limits as well).
N_BASIS_MAX = 10_000
_UNIT_SUFFIX = re.compile(r"(?:_|\[)(m|mm|cm|rad|deg|s|m/s|rad/s)\]?$")


def register(subparsers: argparse._SubParsersAction) -> None:
    learn = subparsers.add_parser(
        "learn",
        help="learn a demonstration CSV as a DMP and save it in a primitive library (JSON)",
        description="Fit a DMP to a demonstration CSV whose header names the columns ('t' in seconds first). "
        "A hand CSV from 'manualbot track' (mm) is converted to metres; the RMSE is printed in stated units.",
    )
    learn.add_argument("csv", type=Path, help="demonstration CSV (t first; e.g. the output of 'manualbot track')")
    add_out(learn, "library JSON to write (added to if it exists)", required=True)
    learn.add_argument("--label", default="demonstration", help="label of the primitive (default: demonstration)")
    learn.add_argument("--columns", help="comma-separated columns to learn (default: all but t and flags)")
    learn.add_argument("--n-basis", type=int_range(1, N_BASIS_MAX), default=50,
                       help=f"basis functions per dimension, 1..{N_BASIS_MAX} (default 50)")
    learn.add_argument("--formulation", choices=("pastor", "ijspeert"), default="pastor",
                       help="DMP transformation system: Pastor et al. 2009 (default) or Ijspeert et al. 2013")
    learn.add_argument("--replace", action="store_true", help="replace a primitive of the same label")
    add_json(learn)
    learn.set_defaults(run=run_learn)


def reproduction_rmse(dmp: DMP, t: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """(D,) RMSE per dimension of the replay against the demonstration, at its time stamps."""
    replay = dmp.rollout(dt=float(np.min(np.diff(t))) / 4)
    on_demo = np.column_stack([np.interp(t - t[0], replay.t, replay.y[:, j]) for j in range(Y.shape[1])])
    return np.sqrt(np.mean((on_demo - Y) ** 2, axis=0))


def column_unit(name: str) -> str | None:
    """The unit a column name states (``x_m``, ``angle[rad]``), else None."""
    m = _UNIT_SUFFIX.search(name)
    return m.group(1) if m else None


def rmse_by_unit(columns: list[str], units: list[str | None], rmse: np.ndarray) -> dict[str, float]:
    """RMSE over the columns of each unit (``"unstated"`` for columns that name none)."""
    groups: dict[str, list[float]] = {}
    for u, r in zip(units, rmse, strict=True):
        groups.setdefault(u or "unstated", []).append(float(r))
    return {u: float(np.sqrt(np.mean(np.square(v)))) for u, v in groups.items()}


def _describe(unit: str, value: float) -> str:
    if unit == "m":
        return f"{value * 1e3:.4g} mm"
    if unit == "1":
        return f"{value:.3g} (dimensionless)"
    if unit == "unstated":
        return f"{value:.3g} (in the CSV's units: its header states none)"
    return f"{value:.4g} {unit}"


def run_learn(args: argparse.Namespace) -> int:
    input_file(args.csv, "demonstration CSV")
    output_file(args.out, "library JSON")
    columns = [c.strip() for c in args.columns.split(",")] if args.columns else None
    data = read_demonstration_csv(args.csv, columns)
    Y = data.Y
    if is_hand_csv(data.units):
        Y, units = hand_csv_to_si(data.columns, data.Y)
        unit_note = "SI (converted from the hand CSV's mm): " + ", ".join(f"{c} [{u}]" for c, u in zip(data.columns, units, strict=True))
        column_units: list[str | None] = list(units)
    else:
        column_units = [column_unit(c) for c in data.columns]
        unit_note = data.units
    dmp = DMP(n_dims=Y.shape[1], n_basis=args.n_basis, formulation=args.formulation).fit(data.t, Y)
    library = PrimitiveLibrary.load(args.out) if args.out.exists() else PrimitiveLibrary()
    library.add(args.label, dmp, {"columns": data.columns, "units": unit_note,
                                  "column_units": column_units, "source": str(args.csv)}, replace=args.replace)
    library.save(args.out)
    rmse = reproduction_rmse(dmp, data.t, Y)
    by_unit = rmse_by_unit(data.columns, column_units, rmse)
    result = {
        "library": str(args.out),
        "label": args.label,
        "columns": data.columns,
        "column_units": column_units,
        "n_samples": len(data.t),
        "duration_s": dmp.tau,
        "reproduction_rmse": float(np.sqrt(np.mean(rmse ** 2))),
        "reproduction_rmse_by_column": dict(zip(data.columns, rmse.tolist(), strict=True)),
        "reproduction_rmse_by_unit": by_unit,
        "primitives": library.labels,
    }
    if args.json:
        print_json(result)
    else:
        print(f"learned {args.label!r}: {len(data.columns)} dimensions, {len(data.t)} samples, {dmp.tau:.3f} s -> {args.out}")
        parts = []
        for unit, value in by_unit.items():
            cols = [c for c, cu in zip(data.columns, column_units, strict=True) if (cu or "unstated") == unit]
            parts.append(_describe(unit, value) + ("" if unit == "unstated" else f" over {', '.join(cols)}"))
        print("reproduction RMSE: " + "; ".join(parts))
        print(f"library now holds: {', '.join(library.labels)}")
    return 0
