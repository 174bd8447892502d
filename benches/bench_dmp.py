"""manualbot's DMP engine side by side with movement_primitives (DFKI), in one process.

Same data (``shared/data/demos/demo_8d.csv``: 8-D, 1000 samples, dt 0.01 s), same settings
(50 basis functions per dimension, Pastor form, the peer's gains K = 25 * 6.25, D = 25).
Prints a table and, as its last line, one JSON object with the medians and the ratios
(peer time / manualbot time; > 1 means manualbot is faster).

    python benches/bench_dmp.py [--quick] [--csv PATH]

movement_primitives is a bench-only dependency (``pip install -e .[bench]``). Its 1000-goal
batch would take about half a minute, so it runs a subset of the goals and the time is scaled
to 1000 (per-rollout cost is constant); the table says how many it ran.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from manualbot.dmp import DMP
from datapath import data_root

HERE = Path(__file__).resolve().parent
DEFAULT_CSV = data_root() / "demos" / "demo_8d.csv"
ALPHA_Y, BETA_Y = 25.0, 6.25  # the peer's default gains: K = alpha*beta, D = alpha


def median_ms(fn: Callable[[], object], repeats: int, warmup: int = 1) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e3


def position_rmse(a: np.ndarray, b: np.ndarray) -> float:
    n = min(len(a), len(b))
    return float(np.sqrt(np.mean(np.sum((a[:n, :3] - b[:n, :3]) ** 2, axis=1))))


def peak_acc(Y: np.ndarray, dt: float) -> float:
    acc = np.gradient(np.gradient(Y[:, :3], dt, axis=0), dt, axis=0)
    return float(np.max(np.linalg.norm(acc[5:-5], axis=1)))


def bench_manualbot(t: np.ndarray, Y: np.ndarray, goals: np.ndarray, repeats: int, new_goal: np.ndarray) -> dict[str, float]:
    dmp = DMP(n_dims=Y.shape[1], n_basis=50, K=ALPHA_Y * BETA_Y, D=ALPHA_Y)
    out: dict[str, float] = {}
    out["fit_ms"] = median_ms(lambda: dmp.fit(t, Y), repeats)
    out["rollout_ms"] = median_ms(lambda: dmp.rollout(), repeats)
    out["batch_1000_ms"] = median_ms(lambda: dmp.rollout_batch(goals), max(3, repeats // 20))
    repro = dmp.rollout()
    out["rmse_mm"] = position_rmse(repro.y, Y)
    out["final_error_mm"] = float(np.linalg.norm(repro.y[-1, :3] - Y[-1, :3]))
    # Online goal change at mid-movement, then as long again to settle.
    exe = dmp.start_execution()
    path = [exe.y.copy()]
    n = len(t)
    for k in range(2 * (n - 1)):
        exe.step(0.01, goal=new_goal if k == n // 2 else None)
        path.append(exe.y.copy())
    path_arr = np.array(path)
    out["goal_change_error_mm"] = float(np.linalg.norm(path_arr[-1, :3] - new_goal[:3]))
    out["goal_change_peak_acc_ratio"] = peak_acc(path_arr, 0.01) / peak_acc(repro.y, 0.01)
    return out


def bench_peer(t: np.ndarray, Y: np.ndarray, goals: np.ndarray, repeats: int, new_goal: np.ndarray, n_batch: int) -> dict[str, float] | None:
    try:
        from movement_primitives.dmp import DMP as PeerDMP
    except ImportError as err:
        print(f"movement_primitives not installed ({err}); install the bench extra: pip install -e .[bench]")
        return None
    T = float(t[-1] - t[0])
    peer = PeerDMP(n_dims=Y.shape[1], execution_time=T, dt=0.01, n_weights_per_dim=50, alpha_y=ALPHA_Y, beta_y=BETA_Y)
    out: dict[str, float] = {}
    out["fit_ms"] = median_ms(lambda: peer.imitate(t, Y), max(3, repeats // 10))
    peer.configure(start_y=Y[0], goal_y=Y[-1])
    out["rollout_ms"] = median_ms(lambda: peer.open_loop(), max(3, repeats // 20))

    def batch() -> None:
        for g in goals[:n_batch]:
            peer.configure(start_y=Y[0], goal_y=g)
            peer.open_loop()

    out["batch_1000_ms"] = median_ms(batch, 1, warmup=0) * (len(goals) / n_batch)
    out["batch_goals_run"] = float(n_batch)
    peer.configure(start_y=Y[0], goal_y=Y[-1])
    _, repro = peer.open_loop()
    out["rmse_mm"] = position_rmse(repro, Y)
    out["final_error_mm"] = float(np.linalg.norm(repro[-1, :3] - Y[-1, :3]))
    peer.configure(start_y=Y[0], goal_y=Y[-1])
    peer.reset()
    y, yd = Y[0].copy(), np.zeros(Y.shape[1])
    path = [y.copy()]
    n = len(t)
    for k in range(n - 1):
        if k == n // 2:
            peer.configure(goal_y=new_goal)
        y, yd = peer.step(y, yd)
        path.append(np.array(y, copy=True))
    path_arr = np.array(path)
    out["goal_change_error_mm"] = float(np.linalg.norm(path_arr[-1, :3] - new_goal[:3]))
    out["goal_change_peak_acc_ratio"] = peak_acc(path_arr, 0.01) / peak_acc(repro, 0.01)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="a short run (fewer repeats, fewer peer goals)")
    parser.add_argument("--csv", type=Path, default=DEFAULT_CSV, help="demonstration CSV (t + 8 columns)")
    args = parser.parse_args()
    if not args.csv.exists():
        raise SystemExit(f"{args.csv} not found (the shared reference data; set MANUALBOT_DATA)")
    data = np.loadtxt(args.csv, delimiter=",", skiprows=1)
    t, Y = data[:, 0], data[:, 1:]
    rng = np.random.default_rng(0)
    goals = Y[-1] + rng.normal(0.0, 50.0, (1000, Y.shape[1])) * np.r_[np.ones(3), np.zeros(Y.shape[1] - 3)]
    new_goal = Y[-1].copy()
    new_goal[:3] += [80.0, -40.0, 0.0]
    repeats = 20 if args.quick else 200
    ours = bench_manualbot(t, Y, goals, repeats, new_goal)
    peer = bench_peer(t, Y, goals, repeats, new_goal, n_batch=10 if args.quick else 100)

    rows = [
        ("fit (ms)", "fit_ms"),
        ("rollout 1000 steps (ms)", "rollout_ms"),
        ("1000 rollouts, new goals (ms)", "batch_1000_ms"),
        ("reproduction RMSE (mm)", "rmse_mm"),
        ("final error (mm)", "final_error_mm"),
        ("goal change: final error (mm)", "goal_change_error_mm"),
        ("goal change: peak acc / demo", "goal_change_peak_acc_ratio"),
    ]
    print(f"DMP bench on {args.csv.name}: 8-D, {len(t)} samples, 50 basis, Pastor, K={ALPHA_Y * BETA_Y}, D={ALPHA_Y}")
    print(f"threads: rayon default ({os.cpu_count()} cores) for the batch, one core otherwise")
    print(f"{'':34s}{'manualbot':>14s}{'movement_primitives':>22s}{'ratio':>10s}")
    ratios = {}
    for name, key in rows:
        p = f"{peer[key]:.4g}" if peer else "-"
        ratio = ""
        if peer and key.endswith("_ms"):
            ratios[key] = peer[key] / ours[key]
            ratio = f"{ratios[key]:.1f}x"
        print(f"{name:34s}{ours[key]:>14.4g}{p:>22s}{ratio:>10s}")
    if peer:
        print(f"(the peer's batch ran {int(peer['batch_goals_run'])} of the 1000 goals, scaled to 1000)")
    print(json.dumps({"bench": "dmp", "quick": args.quick, "manualbot": ours, "movement_primitives": peer, "ratios": ratios}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
