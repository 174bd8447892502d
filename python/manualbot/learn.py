"""Learn a demonstration as a DMP and replay it the ways the robot will need (the DMP half of
``manualbot demo``): reproduce it, send it to moved goals, slow it down, change the goal while
it runs. Each replay is measured, plotted and saved, so the report says how well it worked."""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from manualbot import atomicio, limits
from manualbot.dmp import DMP, Execution, PrimitiveLibrary, Trajectory
from manualbot.errors import InvalidDemonstration, InvalidParameter
from manualbot.plots.dmp import plot_adapted_3d, plot_goal_change, plot_reproduction


@dataclass
class ReplayReport:
    """Numbers of one learn-and-replay run (lengths in the demonstration's units)."""

    n_samples: int
    n_dims: int
    n_basis: int
    fit_ms: float
    reproduction_rmse: float
    goal_error: float
    shifted_goal_errors: list[float]
    slow_path_rmse: float
    goal_change_error: float
    goal_change_peak_acceleration_ratio: float
    files: dict[str, str] = field(default_factory=dict)

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def _position_rmse(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    return float(np.sqrt(np.mean(np.sum((a[:, :3] - b[:, :3]) ** 2, axis=1))))


def _peak_acceleration(traj: Trajectory) -> float:
    return float(np.max(np.linalg.norm(traj.ydd[:, :3], axis=1)))


def _state(exe: Execution) -> tuple[float, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    return exe.t, exe.y, exe.yd, exe.ydd


def learn_and_replay(
    t: NDArray[np.float64],
    Y: NDArray[np.float64],
    columns: Sequence[str],
    out_dir: str | Path,
    *,
    units: str = "",
    n_basis: int = 50,
    goal_shifts: Sequence[Sequence[float]] = ((0.08, -0.04, 0.0), (-0.05, 0.06, 0.02)),
    label: str = "reach",
) -> ReplayReport:
    """Fit a DMP to ``(t, Y)`` (the first three columns are a position), replay it and write
    ``library.json``, ``reproduction.csv``, three plots and ``dmp_summary.json`` to ``out_dir``."""
    t = limits.array("t", t, np.float64, ndim=1, finite=True)
    Y = limits.array("Y", Y, np.float64, ndim=2, finite=True)
    if Y.shape[0] != len(t) or Y.shape[1] < 3 or len(columns) != Y.shape[1]:
        raise InvalidDemonstration(f"Y must be (len(t), >= 3) with one column name each, got {Y.shape} for {len(t)} times and {len(columns)} names")
    n_basis = limits.count("n_basis", n_basis, limits.MAX_BASIS, 1)
    shifts = limits.array("goal_shifts", goal_shifts, np.float64, ndim=2, finite=True)
    if shifts.shape[1] != 3 or len(shifts) == 0:
        raise InvalidParameter(f"goal_shifts must be (K >= 1, 3) offsets, got {shifts.shape}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InvalidParameter(f"{out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    dmp = DMP(n_dims=Y.shape[1], n_basis=n_basis)
    t0 = time.perf_counter()
    dmp.fit(t, Y)
    fit_ms = (time.perf_counter() - t0) * 1e3
    dt = float(np.median(np.diff(t)))

    # Reproduction on the demonstration's own time stamps' grid.
    repro = dmp.rollout(dt=dt)
    demo_on_grid = np.column_stack([np.interp(repro.t, t - t[0], Y[:, j]) for j in range(Y.shape[1])])
    rmse = _position_rmse(repro.y, demo_on_grid)
    goal_error = float(np.linalg.norm(repro.y[-1, :3] - Y[-1, :3]))

    # New goals: the cup moved.
    shifted, shifted_errors, labels = [], [], []
    for shift in goal_shifts:
        goal = Y[-1].copy()
        goal[:3] += np.asarray(shift, dtype=np.float64)
        traj = dmp.rollout(goal=goal, dt=dt, tail=dmp.tau)
        shifted.append(traj)
        shifted_errors.append(float(np.linalg.norm(traj.y[-1, :3] - goal[:3])))
        labels.append("goal + (" + ", ".join(f"{v:+.2f}" for v in shift) + ")")

    # Temporal scaling: 1.5 x slower must trace the same path.
    slow = dmp.rollout(tau=1.5 * dmp.tau, dt=dt / 2)
    slow_on_base = np.column_stack([np.interp(repro.t * 1.5, slow.t, slow.y[:, j]) for j in range(3)])
    slow_rmse = _position_rmse(slow_on_base, repro.y)

    # Online goal change at mid-movement.
    new_goal = Y[-1].copy()
    new_goal[:3] += np.asarray(goal_shifts[0], dtype=np.float64)
    n_half = int(round(0.5 * dmp.tau / dt))
    n_total = int(round(2.0 * dmp.tau / dt))
    exe = dmp.start_execution()
    samples = [_state(exe)]
    for k in range(n_total):
        exe.step(dt, goal=new_goal if k == n_half else None)
        samples.append(_state(exe))
    changed = Trajectory(*(np.array(col) for col in zip(*samples)))
    start_row = dmp.rollout(dt=dt, tail=dmp.tau)
    t_change = n_half * dt
    change_error = float(np.linalg.norm(changed.y[-1, :3] - new_goal[:3]))
    peak_ratio = _peak_acceleration(changed) / _peak_acceleration(repro)

    lib = PrimitiveLibrary()
    lib.add(label, dmp, {"units": units, "columns": list(columns), "n_samples": len(t), "source": "embedded reach demonstration"})
    files = {
        "library": str(lib.save(out / "library.json")),
        "reproduction_csv": str(repro.to_csv(out / "reproduction.csv", columns, units)),
        "fig_reproduction": str(plot_reproduction(t - t[0], Y, repro, columns, out / "fig_3_11_reproduction.png", units=units)),
        "fig_adapted": str(plot_adapted_3d(Y, [repro, *shifted], ["reproduction", *labels], out / "fig_3_12_adapted_goals.png")),
        "fig_goal_change": str(plot_goal_change(start_row, changed, t_change, out / "fig_3_13_goal_change.png", columns[:3],
                                                units=units)),
    }
    report = ReplayReport(
        n_samples=len(t),
        n_dims=Y.shape[1],
        n_basis=n_basis,
        fit_ms=fit_ms,
        reproduction_rmse=rmse,
        goal_error=goal_error,
        shifted_goal_errors=shifted_errors,
        slow_path_rmse=slow_rmse,
        goal_change_error=change_error,
        goal_change_peak_acceleration_ratio=peak_ratio,
        files=files,
    )
    atomicio.write_text(out / "dmp_summary.json", json.dumps(report.to_dict(), indent=1))
    return report
