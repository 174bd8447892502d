"""DMP engine through its Python face, on the shared reference demonstration (mm, 10 ms)."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from manualbot import errors
from manualbot.dmp import DMP, CartesianDMP, DMPSequence, PrimitiveLibrary, read_demonstration_csv
from conftest import DATA, missing_reason

SHARED = DATA
DEMO_CSV = SHARED / "demos" / "demo_8d.csv"


@pytest.fixture(scope="module")
def demo() -> tuple[np.ndarray, np.ndarray]:
    if not DEMO_CSV.exists():
        pytest.skip(missing_reason(SHARED / "demos" / "demo_8d.csv"))
    data = np.loadtxt(DEMO_CSV, delimiter=",", skiprows=1)
    return data[:, 0], data[:, 1:]


@pytest.fixture(scope="module")
def fitted(demo: tuple[np.ndarray, np.ndarray]) -> DMP:
    t, Y = demo
    return DMP(n_dims=8, n_basis=50).fit(t, Y)


def position_rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((a[:, :3] - b[:, :3]) ** 2, axis=1))))


def peak_acc(ydd: np.ndarray) -> float:
    return float(np.max(np.linalg.norm(ydd[:, :3], axis=1)))


@pytest.mark.parametrize("formulation", ["pastor", "ijspeert"])
def test_reproduction_within_ten_microns(demo, formulation: str) -> None:
    t, Y = demo
    dmp = DMP(8, n_basis=50, formulation=formulation).fit(t, Y)
    traj = dmp.rollout()
    assert traj.y.shape == Y.shape
    assert position_rmse(traj.y, Y) <= 0.01  # mm
    assert np.linalg.norm(traj.y[-1, :3] - Y[-1, :3]) <= 0.1


def test_shifted_goal_reached_with_shape_kept(fitted: DMP, demo) -> None:
    t, Y = demo
    goal = Y[-1].copy()
    goal[:3] += [80.0, -40.0, 0.0]
    traj = fitted.rollout(goal=goal, tail=fitted.tau)
    assert np.linalg.norm(traj.y[-1, :3] - goal[:3]) <= 0.1
    # Shape: the demonstrated z bump over the straight start-goal line is kept (z goal unchanged).
    n = len(t)
    line = np.linspace(Y[0, 2], Y[-1, 2], n)
    assert np.max(traj.y[:n, 2] - line) == pytest.approx(np.max(Y[:, 2] - line), rel=0.05)
    # Pastor form: the path shifts smoothly, never overshooting the shift by much.
    assert np.max(traj.y[:, 0]) <= goal[0] + 1.0


def test_double_duration_same_path(fitted: DMP) -> None:
    base = fitted.rollout()
    slow = fitted.rollout(tau=2 * fitted.tau)
    assert len(slow) == 2 * len(base) - 1
    assert position_rmse(slow.y[::2], base.y) < 0.01
    np.testing.assert_allclose(slow.yd[::2], base.yd / 2, atol=1e-3)


def test_online_goal_change_smooth_and_reaches_goal(fitted: DMP, demo) -> None:
    _, Y = demo
    reference_peak = peak_acc(fitted.rollout().ydd)
    new_goal = Y[-1].copy()
    new_goal[:3] += [80.0, -40.0, 0.0]
    exe = fitted.start_execution()
    dt = 0.01
    n = int(round(2 * fitted.tau / dt))
    accs = []
    for k in range(n):
        exe.step(dt, goal=new_goal if k == n // 4 else None)
        accs.append(exe.ydd.copy())
    assert np.linalg.norm(exe.y[:3] - new_goal[:3]) <= 1.0
    assert peak_acc(np.array(accs)) <= 1.5 * reference_peak
    np.testing.assert_allclose(exe.goal_target, new_goal)


def test_execution_without_goal_change_matches_rollout(fitted: DMP) -> None:
    traj = fitted.rollout()
    run = fitted.start_execution().run(0.01, len(traj) - 1)
    np.testing.assert_allclose(run.y, traj.y[1:], atol=1e-6)


def test_batch_equals_single_rollouts(fitted: DMP) -> None:
    goals = fitted.goal + np.array([[10.0 * b, -5.0 * b, 2.0 * b, 0, 0, 0, 0, 0] for b in range(6)])
    batch = fitted.rollout_batch(goals, tail=0.0)  # fixed length: exactly tau
    assert batch.shape == (6, 1000, 8)
    for b in (0, 3, 5):
        np.testing.assert_allclose(batch[b], fitted.rollout(goal=goals[b], tail=0.0).y, atol=1e-9)
    settled = fitted.rollout_batch(goals)  # default: until every rollout is on its goal
    assert settled.shape[1] > 1000 and np.all(np.linalg.norm(settled[:, -1, :3] - goals[:, :3], axis=1) <= 0.1)


def test_batch_releases_the_gil(fitted: DMP) -> None:
    goals = np.repeat(fitted.goal[None], 400, axis=0)
    ticks = []
    stop = threading.Event()

    def ticker() -> None:
        while not stop.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    thread = threading.Thread(target=ticker)
    thread.start()
    try:
        start = time.perf_counter()
        for _ in range(5):
            fitted.rollout_batch(goals)
        elapsed = time.perf_counter() - start
    finally:
        stop.set()
        thread.join()
    # The other thread kept running during the Rust calls (not a timing bound: a count of wake-ups).
    assert len([t for t in ticks if t > start]) >= max(2, int(elapsed / 0.01))


def test_start_equals_goal_pastor_only() -> None:
    t = np.linspace(0, 2, 201)
    # A closed loop: out and back to where it started.
    Y = np.column_stack([np.sin(np.pi * t) ** 2, 0.5 * np.sin(np.pi * t) ** 2])
    traj = DMP(2, 30).fit(t, Y).rollout()
    assert np.max(np.abs(traj.y - Y)) < 1e-3
    with pytest.raises(errors.InvalidDemonstration, match="start equals goal"):
        DMP(2, 30, formulation="ijspeert").fit(t, Y)


def test_fit_many_learns_the_mean(demo) -> None:
    t, Y = demo
    dmp = DMP(8).fit_many([(t, Y), (t, Y * 1.02)])
    assert position_rmse(dmp.rollout().y, Y * 1.01) < 0.05
    np.testing.assert_allclose(dmp.goal, Y[-1] * 1.01)


def test_non_uniform_time_stamps(demo) -> None:
    t, Y = demo
    keep = np.sort(np.random.default_rng(3).choice(np.arange(1, len(t) - 1), 700, replace=False))
    keep = np.concatenate([[0], keep, [len(t) - 1]])
    dmp = DMP(8).fit(t[keep], Y[keep])
    assert position_rmse(dmp.rollout(dt=0.01).y, Y) < 0.05


def test_given_derivatives_are_used(demo) -> None:
    t, Y = demo
    Yd = np.gradient(Y, t, axis=0)
    Ydd = np.gradient(Yd, t, axis=0)
    a = DMP(8).fit(t, Y, Yd, Ydd)
    b = DMP(8).fit(t, Y, np.zeros_like(Y), np.zeros_like(Y))
    assert position_rmse(a.rollout().y, Y) < 0.1
    assert position_rmse(b.rollout().y, Y) > 1.0


def test_obstacle_avoidance_keeps_distance() -> None:
    t = np.linspace(0, 1, 101)
    s = t**3 * (10 - 15 * t + 6 * t**2)
    Y = np.column_stack([s, np.zeros_like(s), np.zeros_like(s)])
    dmp = DMP(3, 30).fit(t, Y)
    obstacle = np.array([[0.5, 0.02, 0.0]])
    free = dmp.rollout()
    avoided = dmp.rollout(obstacles=obstacle, tail=1.0)
    d_free = np.min(np.linalg.norm(free.y - obstacle, axis=1))
    d_avoid = np.min(np.linalg.norm(avoided.y - obstacle, axis=1))
    assert d_avoid > d_free + 0.01
    assert np.linalg.norm(avoided.y[-1] - Y[-1]) < 0.01


def test_cartesian_dmp_reproduces_pose() -> None:
    t = np.linspace(0, 2, 201)
    u = t / 2
    s = u**3 * (10 - 15 * u + 6 * u**2)
    P = np.column_stack([0.3 + 0.2 * s, -0.1 + 0.3 * s, 0.2 + 0.05 * np.sin(np.pi * s)])
    angle = 1.2 * s
    axis = np.array([0.0, 0.6, 0.8])
    Q = np.column_stack([np.cos(angle / 2), np.sin(angle / 2)[:, None] * axis])
    dmp = CartesianDMP(n_basis=40).fit(t, P, Q)
    out = dmp.rollout()
    assert np.max(np.linalg.norm(out.p - P, axis=1)) < 1e-3
    dots = np.abs(np.sum(out.q * Q, axis=1))
    assert np.degrees(2 * np.arccos(np.clip(dots, -1, 1))).max() < 0.5
    np.testing.assert_allclose(np.linalg.norm(out.q, axis=1), 1.0, atol=1e-9)
    # A new goal orientation is reached.
    q_goal = np.array([np.cos(0.9), 0.0, 0.0, np.sin(0.9)])
    new = dmp.rollout(q_goal=q_goal, tail=2.0)
    assert np.degrees(2 * np.arccos(min(1.0, abs(float(new.q[-1] @ q_goal))))) < 0.5


def test_sequence_continuous_and_at_rest() -> None:
    # Reach, pause, move on: segmented at the pause as the segmentation stage does.
    t = np.linspace(0, 2, 201)
    u = t / 2
    ramp = u**3 * (10 - 15 * u + 6 * u**2)
    reach = np.column_stack([0.3 * ramp, 0.1 * np.sin(np.pi * u) ** 2, 0.2 * ramp])
    move = reach[-1] + np.column_stack([-0.1 * ramp, 0.2 * ramp, 0.05 * np.sin(np.pi * u) ** 2])
    a, b = DMP(3).fit(t, reach), DMP(3).fit(t, move)
    goals = [reach[-1] + [0.02, 0, 0], move[-1] + [0.02, 0.01, 0]]
    traj, joints = DMPSequence([a, b]).rollout(goals=goals, dt=0.01)
    assert len(joints) == 2 and joints[-1] == len(traj) - 1
    j = joints[0]
    peak = np.max(np.abs(traj.yd))
    assert np.max(np.abs(traj.yd[j])) <= 1e-4 * peak  # at rest at the joint
    assert np.max(np.linalg.norm(np.diff(traj.y, axis=0), axis=1)) < 0.01 * 2  # no jump
    np.testing.assert_allclose(traj.y[j], goals[0], atol=1e-4)
    np.testing.assert_allclose(traj.y[-1], goals[1], atol=1e-4)
    assert np.all(np.diff(traj.t) > 0)


def test_library_round_trip(tmp_path: Path, fitted: DMP) -> None:
    lib = PrimitiveLibrary()
    lib.add("approach", fitted, {"units": "mm", "source": "demo_8d.csv"})
    t = np.linspace(0, 1, 50)
    P = np.column_stack([t, t**2, np.zeros_like(t)])
    Q = np.tile([1.0, 0, 0, 0], (50, 1))
    lib.add("grasp", CartesianDMP(10).fit(t, P, Q))
    path = lib.save(tmp_path / "library.json")
    back = PrimitiveLibrary.load(path)
    assert back.labels == ["approach", "grasp"]
    assert back.meta("approach")["units"] == "mm"
    np.testing.assert_array_equal(back.get("approach").rollout().y, fitted.rollout().y)
    np.testing.assert_array_equal(back.get("grasp").rollout().q, lib.get("grasp").rollout().q)
    with pytest.raises(KeyError, match="withdraw"):
        back.get("withdraw")


def test_library_rejects_truncated_and_other_versions(tmp_path: Path, fitted: DMP) -> None:
    lib = PrimitiveLibrary()
    lib.add("approach", fitted)
    path = lib.save(tmp_path / "lib.json")
    text = path.read_text()
    (tmp_path / "cut.json").write_text(text[: len(text) // 2])
    with pytest.raises(errors.LibraryFormatError, match="truncated"):
        PrimitiveLibrary.load(tmp_path / "cut.json")
    data = json.loads(text)
    data["version"] = 99
    (tmp_path / "v99.json").write_text(json.dumps(data))
    with pytest.raises(errors.LibraryFormatError, match="version 99"):
        PrimitiveLibrary.load(tmp_path / "v99.json")
    data["version"] = 1
    data["primitives"][0]["dmp"]["weights"] = [[1.0, 2.0]]
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(errors.LibraryFormatError):
        PrimitiveLibrary.load(tmp_path / "bad.json")


@pytest.mark.parametrize(
    ("t", "Y", "match"),
    [
        (np.array([0.0, 0.1, np.nan, 0.3]), np.zeros((4, 2)), "not finite"),
        (np.linspace(0, 1, 4), np.array([[0, 0], [1, np.inf], [2, 0], [3, 0]], float), "not finite"),
        (np.linspace(0, 1, 2), np.zeros((2, 2)), "at least 3 samples"),
        (np.array([0.0, 0.2, 0.2, 0.4]), np.zeros((4, 2)), "increase strictly"),
        (np.array([0.0, 0.3, 0.2, 0.4]), np.zeros((4, 2)), "increase strictly"),
        (np.linspace(0, 1, 4), np.zeros((5, 2)), "shape"),
        (np.linspace(0, 1, 4), np.zeros((4, 3)), "shape"),
    ],
)
def test_bad_demonstrations_raise(t: np.ndarray, Y: np.ndarray, match: str) -> None:
    with pytest.raises(errors.InvalidDemonstration, match=match):
        DMP(2).fit(t, Y)


def test_bad_parameters_raise(fitted: DMP) -> None:
    with pytest.raises(errors.InvalidParameter, match="n_basis"):
        DMP(2, n_basis=0)
    with pytest.raises(errors.InvalidParameter, match="n_dims"):
        DMP(0)
    with pytest.raises(errors.InvalidParameter, match="formulation"):
        DMP(2, formulation="spline")
    with pytest.raises(errors.InvalidParameter, match="tau"):
        fitted.rollout(tau=0.0)
    with pytest.raises(errors.InvalidParameter, match="dt"):
        fitted.rollout(dt=-0.01)
    with pytest.raises(errors.InvalidInput, match="goal"):
        fitted.rollout(goal=np.zeros(3))
    with pytest.raises(errors.InvalidInput, match="not finite"):
        fitted.rollout(goal=np.full(8, np.nan))
    with pytest.raises(errors.NotFitted):
        DMP(2).rollout()
    with pytest.raises(errors.InvalidParameter, match="dt"):
        fitted.start_execution().step(0.0)
    assert isinstance(errors.InvalidParameter("x"), ValueError)
    assert isinstance(errors.NotFitted("x"), RuntimeError)


def test_read_demonstration_csv(tmp_path: Path) -> None:
    path = tmp_path / "demo.csv"
    path.write_text("# units: x [m]\nt,x,y,valid\n0,0,1,1\n0.1,0.5,1,1\n0.2,1,1,1\n")
    data = read_demonstration_csv(path)
    assert data.columns == ["x", "y"] and data.Y.shape == (3, 2) and data.units == "units: x [m]"
    (tmp_path / "bad.csv").write_text("time,x\n0,1\n")
    with pytest.raises(errors.InvalidDemonstration, match="first column must be 't'"):
        read_demonstration_csv(tmp_path / "bad.csv")
    (tmp_path / "nan.csv").write_text("t,x\n0,1\n0.1,abc\n")
    with pytest.raises(errors.InvalidDemonstration, match="non-numeric"):
        read_demonstration_csv(tmp_path / "nan.csv")


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(min_value=20, max_value=300),
    duration=st.floats(min_value=0.2, max_value=20.0),
    amplitude=st.lists(st.floats(min_value=-5.0, max_value=5.0), min_size=1, max_size=4),
    frequency=st.floats(min_value=0.2, max_value=1.5),
)
def test_property_random_smooth_demonstrations(n: int, duration: float, amplitude: list[float], frequency: float) -> None:
    """Any smooth demonstration: fitted, it starts at its start, ends at its goal and stays
    close to the data; the learned forcing term is finite."""
    t = np.linspace(0.0, duration, n)
    u = t / duration
    ramp = u**3 * (10 - 15 * u + 6 * u**2)
    Y = np.column_stack([a * ramp + 0.1 * a * np.sin(2 * np.pi * frequency * u) ** 2 for a in amplitude])
    dmp = DMP(len(amplitude), n_basis=min(30, n)).fit(t, Y)
    traj = dmp.rollout(dt=duration / (n - 1))
    scale = max(1.0, float(np.max(np.abs(Y))))
    np.testing.assert_allclose(traj.y[0], Y[0], atol=1e-12)
    assert np.max(np.abs(traj.y[-1] - Y[-1])) < 0.02 * scale
    assert np.max(np.abs(traj.y - Y[: len(traj)])) < 0.05 * scale
    assert np.all(np.isfinite(dmp.weights))
