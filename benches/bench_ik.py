"""LWA3 inverse kinematics: manualbot's solvers against roboticstoolbox-python ``ik_LM``, TRAC-IK
(pytracik), EAIK and ikpy on the same random targets, in one run.

Targets: FK of uniformly random in-limit configurations of ``../shared/data/lwa3/lwa3.urdf``.
Success: the returned configuration is within the joint limits and reaches the target to
< 1 mm and < 1 deg (checked with manualbot's FK, which the script first checks against each
peer's own FK). Times are medians of single calls from Python (each library's overhead
included); manualbot's batch rows are wall time / poses of one parallel call (2 cores here).

    python benches/bench_ik.py [--quick] [--n 1000]

Prints a table, then one JSON line with success rates, medians and ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from manualbot.kinematics import Arm
from datapath import data_root

URDF = data_root() / "lwa3" / "lwa3.urdf"


@dataclass
class Row:
    name: str
    kind: str
    n: int
    success: float
    median_us: float
    note: str = ""
    extra: dict[str, float] = field(default_factory=dict)


def check(arm: Arm, Ts: np.ndarray, Q: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Per target: solved, within limits, < 1 mm and < 1 deg."""
    lo, hi = arm.limits
    Qv = np.where(ok[:, None], np.nan_to_num(Q), 0.0)
    F = arm.fk_batch(Qv)
    dp = np.linalg.norm(F[:, :3, 3] - Ts[:, :3, 3], axis=1)
    R = np.einsum("nji,njk->nik", F[:, :3, :3], Ts[:, :3, :3])
    dr = np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1, 1))
    inside = np.all((Qv >= lo - 1e-9) & (Qv <= hi + 1e-9), axis=1)
    return ok & inside & (dp < 1e-3) & (dr < np.radians(1.0))


def time_calls(fn: Callable[[int], np.ndarray | None], n: int, dof: int) -> tuple[np.ndarray, np.ndarray, float]:
    Q = np.full((n, dof), np.nan)
    ok = np.zeros(n, bool)
    times = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter_ns()
        q = fn(i)
        times[i] = (time.perf_counter_ns() - t0) / 1e3
        if q is not None:
            Q[i] = q
            ok[i] = True
    return Q, ok, float(np.median(times))


def bench_manualbot(arm: Arm, Ts: np.ndarray, Qtrue: np.ndarray, rows: list[Row], batch_n: int) -> None:
    n = len(Ts)
    q_ref = Qtrue[(np.arange(n) + 1) % n]  # an unrelated configuration as reference
    for method in ("arm_angle", "thesis", "numeric"):
        m = n if method != "numeric" else min(n, 300)

        def call(i: int, method: str = method) -> np.ndarray | None:
            try:
                return arm.ik(Ts[i], method=method)
            except Exception:
                return None

        Q, ok, med = time_calls(call, m, 7)
        rows.append(Row(f"manualbot {method}", "python call", m, float(check(arm, Ts[:m], Q, ok).mean()), med))
    Q, ok, med = time_calls(lambda i: _try(lambda: arm.ik(Ts[i], q_ref=q_ref[i])), n, 7)
    rows.append(Row("manualbot arm_angle q_ref", "python call", n, float(check(arm, Ts, Q, ok).mean()), med))
    # Batch: many poses per call, parallel.
    rng = np.random.default_rng(1)
    lo, hi = arm.limits
    big = arm.fk_batch(rng.uniform(lo, hi, size=(batch_n, 7)))
    for method in ("arm_angle", "thesis"):
        arm.ik_batch(big[:1000], method=method)
        reps = []
        for _ in range(3):
            t0 = time.perf_counter()
            Qb, okb = arm.ik_batch(big, method=method)
            reps.append(time.perf_counter() - t0)
        dt = float(np.median(reps))
        rows.append(
            Row(f"manualbot {method} batch", f"{batch_n} poses/call", batch_n,
                float(check(arm, big, Qb, okb).mean()), dt / batch_n * 1e6,
                extra={"poses_per_s": batch_n / dt})
        )
    Qb = rng.uniform(lo, hi, size=(batch_n, 7))
    reps = []
    for _ in range(3):
        t0 = time.perf_counter()
        arm.fk_batch(Qb)
        reps.append(time.perf_counter() - t0)
    dt = float(np.median(reps))
    rows.append(Row("manualbot fk batch", f"{batch_n} configs/call", batch_n, 1.0, dt / batch_n * 1e6,
                    extra={"poses_per_s": batch_n / dt}))
    _, _, med = time_calls(lambda i: arm.fk(Qtrue[i]).ravel(), n, 16)
    rows.append(Row("manualbot fk", "python call", n, 1.0, med))


def _try(fn: Callable[[], np.ndarray]) -> np.ndarray | None:
    try:
        return fn()
    except Exception:
        return None


def bench_rtb(arm: Arm, Ts: np.ndarray, rows: list[Row], unavailable: dict[str, str]) -> None:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import roboticstoolbox as rtb

            robot = rtb.Robot.URDF(str(URDF))
    except Exception as err:  # noqa: BLE001 - report any install/import problem
        unavailable["roboticstoolbox-python"] = f"{type(err).__name__}: {err}"
        return
    ets = robot.ets(end="tool0")
    q = np.array([0.1, 0.5, -0.2, 1.0, 0.3, -0.7, 0.2])
    assert np.allclose(ets.fkine(q).A, arm.fk(q), atol=1e-9), "roboticstoolbox FK disagrees"
    n = len(Ts)

    def call(i: int) -> np.ndarray | None:
        sol = ets.ik_LM(Ts[i], ilimit=30, slimit=100, joint_limits=True)
        return np.asarray(sol.q).ravel() if bool(np.all(sol.success)) else None

    Q, ok, med = time_calls(call, n, 7)
    rows.append(Row("roboticstoolbox ik_LM", "python call (C++)", n, float(check(arm, Ts, Q, ok).mean()), med,
                    note="30 iterations x 100 restarts, joint limits"))


def bench_tracik(arm: Arm, Ts: np.ndarray, rows: list[Row], unavailable: dict[str, str]) -> None:
    try:
        from trac_ik import TracIK

        solver = TracIK("base_link", "tool0", str(URDF), timeout=0.005, epsilon=1e-5, solver_type="Speed")
    except Exception as err:  # noqa: BLE001
        unavailable["pytracik"] = f"{type(err).__name__}: {err}"
        return
    q = np.array([0.1, 0.5, -0.2, 1.0, 0.3, -0.7, 0.2])
    p, R = solver.fk(q)
    assert np.allclose(p, arm.fk(q)[:3, 3], atol=1e-9) and np.allclose(R, arm.fk(q)[:3, :3], atol=1e-9)
    seed = np.zeros(7)
    n = len(Ts)
    Q, ok, med = time_calls(lambda i: solver.ik(Ts[i][:3, 3], Ts[i][:3, :3], seed), n, 7)
    rows.append(Row("TRAC-IK (pytracik)", "python call (C++)", n, float(check(arm, Ts, Q, ok).mean()), med,
                    note="Speed, 5 ms timeout, eps 1e-5"))


def bench_eaik(arm: Arm, Ts: np.ndarray, rows: list[Row], unavailable: dict[str, str]) -> None:
    try:
        from eaik.IK_URDF import UrdfRobot

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            bot = UrdfRobot(str(URDF), fixed_axes=[(2, 0.0)])  # joint 3 locked at 0: 6R closed form
    except Exception as err:  # noqa: BLE001
        unavailable["eaik"] = f"{type(err).__name__}: {err}"
        return
    q = np.array([0.1, 0.5, 0.0, 1.0, 0.3, -0.7, 0.2])
    assert np.allclose(bot.fwdKin(q), arm.fk(q), atol=1e-9), "EAIK FK disagrees"
    lo, hi = arm.limits
    n = len(Ts)

    def call(i: int) -> np.ndarray | None:
        sol = bot.IK(Ts[i])
        Qs = np.asarray(sol.Q)
        for k in range(sol.num_solutions()):
            if not sol.is_LS[k] and np.all(Qs[k] >= lo - 1e-9) and np.all(Qs[k] <= hi + 1e-9):
                return Qs[k]
        return None

    Q, ok, med = time_calls(call, n, 7)
    rows.append(Row("EAIK (q3 = 0)", "python call (C++)", n, float(check(arm, Ts, Q, ok).mean()), med,
                    note=f"family {bot.getKinematicFamily()}; all branches, then our limit filter"))


def bench_ikpy(arm: Arm, Ts: np.ndarray, rows: list[Row], unavailable: dict[str, str], n: int) -> None:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            from ikpy.chain import Chain

            chain = Chain.from_urdf_file(str(URDF), base_elements=["base_link"])
    except Exception as err:  # noqa: BLE001
        unavailable["ikpy"] = f"{type(err).__name__}: {err}"
        return
    active = [i for i, link in enumerate(chain.links) if link.joint_type == "revolute"]
    if len(active) != 7:
        unavailable["ikpy"] = f"parsed {len(active)} revolute joints, expected 7"
        return
    mask = [i in active for i in range(len(chain.links))]
    chain.active_links_mask = np.array(mask)
    full = np.zeros(len(chain.links))
    q = np.array([0.1, 0.5, -0.2, 1.0, 0.3, -0.7, 0.2])
    full[active] = q
    assert np.allclose(chain.forward_kinematics(full), arm.fk(q), atol=1e-9), "ikpy FK disagrees"

    def call(i: int) -> np.ndarray | None:
        sol = chain.inverse_kinematics_frame(Ts[i], initial_position=np.zeros(len(chain.links)), orientation_mode="all")
        return np.asarray(sol)[active]

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        Q, ok, med = time_calls(call, n, 7)
    rows.append(Row("ikpy", "python call (scipy)", n, float(check(arm, Ts[:n], Q, ok).mean()), med,
                    note="inverse_kinematics_frame, orientation_mode='all'"))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer targets (CI smoke run)")
    ap.add_argument("--n", type=int, default=None, help="targets (default 1000, quick 100)")
    args = ap.parse_args()
    if not URDF.exists():
        print(f"reference data missing: {URDF} (set MANUALBOT_DATA)", file=sys.stderr)
        return 1
    n = args.n or (100 if args.quick else 1000)
    n_ikpy = min(n, 20 if args.quick else 100)
    batch_n = 20_000 if args.quick else 200_000
    arm = Arm.from_urdf(URDF, "base_link", "tool0")
    rng = np.random.default_rng(0)
    lo, hi = arm.limits
    Qtrue = rng.uniform(lo, hi, size=(n, 7))
    Ts = arm.fk_batch(Qtrue)
    rows: list[Row] = []
    unavailable: dict[str, str] = {}
    bench_manualbot(arm, Ts, Qtrue, rows, batch_n)
    bench_rtb(arm, Ts, rows, unavailable)
    bench_tracik(arm, Ts, rows, unavailable)
    bench_eaik(arm, Ts, rows, unavailable)
    bench_ikpy(arm, Ts, rows, unavailable, n_ikpy)

    print(f"LWA3 IK, {n} random in-limit targets ({os.cpu_count()} cores); success = in limits, <1 mm, <1 deg")
    print(f"{'solver':28s} {'how':24s} {'n':>7s} {'success':>8s} {'median':>11s}  note")
    for r in rows:
        extra = f"  {r.extra['poses_per_s'] / 1e6:.2f} M/s" if "poses_per_s" in r.extra else ""
        print(f"{r.name:28s} {r.kind:24s} {r.n:7d} {100 * r.success:7.1f}% {r.median_us:9.2f} us  {r.note}{extra}")
    for name, why in unavailable.items():
        print(f"{name}: not measured ({why})")

    by = {r.name: r for r in rows}
    ours = by["manualbot arm_angle"].median_us
    ratios = {}
    for r in rows:
        if not r.name.startswith("manualbot"):
            ratios[f"{r.name} / manualbot arm_angle"] = r.median_us / ours
            ratios[f"{r.name} / manualbot arm_angle batch"] = r.median_us / by["manualbot arm_angle batch"].median_us
    result = {
        "bench": "ik",
        "n_targets": n,
        "results": {
            r.name: {"kind": r.kind, "n": r.n, "success": r.success, "median_us": r.median_us, **r.extra}
            for r in rows
        },
        "ratios": ratios,
        "unavailable": unavailable,
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
