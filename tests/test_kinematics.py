"""manualbot.kinematics: FK against an independent numpy chain built from the reference URDF,
FK∘IK round trips of every solver, path IK on DMP outputs, bad input, and the CLI."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from manualbot import errors
from manualbot.cli import main as cli_main
from manualbot.kinematics import Arm, Joint, JointPath, pose_matrix, pose_to_position_quaternion
from conftest import DATA as DATA_ROOT
from conftest import missing_reason

DATA = DATA_ROOT
LWA3_URDF = DATA / "lwa3" / "lwa3.urdf"


def needs_data(path: Path) -> Path:
    if not path.exists():
        pytest.skip(missing_reason(path))
    return path


# -- an independent forward kinematics: numpy, straight from the URDF text -------------------


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def numpy_fk_from_urdf(path: Path, Q: np.ndarray) -> np.ndarray:
    """(B, 4, 4) tool poses for configurations Q (B, 7): chain base_link -> tool0 of the URDF,
    Rodrigues rotations about each axis, vectorised over B."""
    root = ET.parse(path).getroot()
    by_child = {j.find("child").get("link"): j for j in root.findall("joint")}
    chain = []
    link = "tool0"
    while link != "base_link":
        j = by_child[link]
        chain.append(j)
        link = j.find("parent").get("link")
    chain.reverse()
    B = Q.shape[0]
    T = np.broadcast_to(np.eye(4), (B, 4, 4)).copy()
    k = 0
    for j in chain:
        o = j.find("origin")
        xyz = [float(v) for v in o.get("xyz", "0 0 0").split()]
        rpy = [float(v) for v in o.get("rpy", "0 0 0").split()]
        O = np.eye(4)
        O[:3, :3] = _rpy(*rpy)
        O[:3, 3] = xyz
        T = T @ O
        if j.get("type") == "revolute":
            a = np.array([float(v) for v in j.find("axis").get("xyz").split()])
            a /= np.linalg.norm(a)
            K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
            th = Q[:, k][:, None, None]
            M = np.broadcast_to(np.eye(4), (B, 4, 4)).copy()
            M[:, :3, :3] = np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * (K @ K)
            T = T @ M
            k += 1
    return T


def random_configs(arm: Arm, n: int, seed: int = 0) -> np.ndarray:
    lo, hi = arm.limits
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, arm.n_joints))


def pose_errors(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (m) and rotation (rad) errors between pose stacks (N, 4, 4)."""
    dp = np.linalg.norm(A[:, :3, 3] - B[:, :3, 3], axis=1)
    R = np.einsum("nji,njk->nik", A[:, :3, :3], B[:, :3, :3])
    cos = np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1, 1)
    return dp, np.arccos(cos)


def round_trip_rate(arm: Arm, Q: np.ndarray, method: str, q_ref: np.ndarray | None = None) -> float:
    Ts = arm.fk_batch(Q)
    S, ok = arm.ik_batch(Ts, method=method, q_ref=q_ref)
    good = ok.copy()
    lo, hi = arm.limits
    Sv = np.where(ok[:, None], S, 0.0)
    dp, dr = pose_errors(arm.fk_batch(Sv), Ts)
    good &= (dp < 1e-3) & (dr < np.radians(1.0))
    good &= np.all((Sv >= lo - 1e-9) & (Sv <= hi + 1e-9), axis=1)
    return float(good.mean())


# -- model --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def arm() -> Arm:
    return Arm.lwa3()


def test_lwa3_description(arm: Arm) -> None:
    assert arm.n_joints == 7 and arm.has_closed_form
    lo, hi = arm.limits
    np.testing.assert_allclose(hi, [3.1415, 1.97, 3.1415, 1.97, 3.1415, 1.97, 3.1415])
    np.testing.assert_allclose(lo, -hi)
    # Stretched pose points straight up: l1 + l2 + l3 + l4 (+ tool).
    assert arm.fk(np.zeros(7))[2, 3] == pytest.approx(0.300 + 0.328 + 0.2765 + 0.1825, abs=1e-12)
    assert Arm.lwa3(tool_length=0.1).fk(np.zeros(7))[2, 3] == pytest.approx(1.187, abs=1e-12)
    assert all(isinstance(j, Joint) and j.type == "revolute" for j in arm.joints)
    assert [j.name for j in arm.joints] == [f"arm_{i}_joint" for i in range(1, 8)]


@pytest.mark.parametrize("tool_length", [0.0, 0.135])
def test_joints_chain_reproduces_fk(tool_length: float) -> None:
    arm = Arm.lwa3(tool_length=tool_length)
    for q in random_configs(arm, 20, seed=1):
        T = np.eye(4)
        for j, qj in zip(arm.joints, q, strict=True):
            T = T @ j.origin @ j.motion(qj)
        np.testing.assert_allclose(T @ arm.T_flange, arm.fk(q), atol=1e-12)
        # The URDF-faithful list (fixed tool joint included) chains to the same pose.
        T = np.eye(4)
        movable = iter(q)
        for j in arm.urdf_joints:
            T = T @ j.origin @ (j.motion(next(movable)) if j.type != "fixed" else np.eye(4))
        np.testing.assert_allclose(T, arm.fk(q), atol=1e-12)


def test_fk_matches_independent_numpy_chain_of_the_urdf(arm: Arm) -> None:
    path = needs_data(LWA3_URDF)
    Q = random_configs(arm, 2000, seed=2)
    expected = numpy_fk_from_urdf(path, Q)
    np.testing.assert_allclose(arm.fk_batch(Q), expected, atol=1e-9)
    from_file = Arm.from_urdf(path, "base_link", "tool0")
    assert from_file.has_closed_form
    np.testing.assert_allclose(from_file.fk_batch(Q), expected, atol=1e-9)
    np.testing.assert_allclose(arm.fk(Q[0]), expected[0], atol=1e-9)
    frames = arm.link_frames(Q[0])
    assert frames.shape == (8, 4, 4)
    np.testing.assert_allclose(frames[-1], expected[0], atol=1e-9)


def test_jacobian_matches_finite_differences(arm: Arm) -> None:
    q = np.array([0.3, -0.8, 0.5, 1.2, -0.4, 0.9, 0.2])
    J = arm.jacobian(q)
    assert J.shape == (6, 7)
    h = 1e-6
    T0 = arm.fk(q)
    for c in range(7):
        dq = np.zeros(7)
        dq[c] = h
        T1 = arm.fk(q + dq)
        np.testing.assert_allclose(J[:3, c], (T1[:3, 3] - T0[:3, 3]) / h, atol=1e-5)
        W = (T1[:3, :3] @ T0[:3, :3].T - np.eye(3)) / h
        np.testing.assert_allclose(J[3:, c], [W[2, 1], W[0, 2], W[1, 0]], atol=1e-5)


# -- IK -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("tool_length", [0.0, 0.12])
def test_arm_angle_round_trip_10000(tool_length: float) -> None:
    arm = Arm.lwa3(tool_length=tool_length)
    Q = random_configs(arm, 10_000, seed=3)
    assert round_trip_rate(arm, Q, "arm_angle") >= 0.999
    refs = random_configs(arm, 1, seed=4)[0]
    assert round_trip_rate(arm, Q, "arm_angle", q_ref=refs) >= 0.999


def test_thesis_round_trip(arm: Arm) -> None:
    Q = random_configs(arm, 10_000, seed=5)
    general = round_trip_rate(arm, Q, "thesis")
    Q0 = Q.copy()
    Q0[:, 2] = 0.0
    Q0[:, 3] = np.abs(Q0[:, 3])
    restricted = round_trip_rate(arm, Q0, "thesis")
    assert restricted == 1.0
    # The restriction's ceiling: most, not all, general targets (~97 %).
    assert 0.95 < general < 0.995
    S, ok = arm.ik_batch(arm.fk_batch(Q0[:50]), method="thesis")
    assert np.all(S[:, 2] == 0.0) and np.all(S[:, 3] >= 0.0)


def test_numeric_round_trip(arm: Arm) -> None:
    Q = random_configs(arm, 200, seed=6)
    assert round_trip_rate(arm, Q, "numeric") >= 0.95


def test_ik_stays_near_reference(arm: Arm) -> None:
    Q = random_configs(arm, 300, seed=7)
    same = 0
    for q in Q:
        same += np.allclose(arm.ik(arm.fk(q), q_ref=q), q, atol=1e-6)
    assert same >= 298


def test_unreachable_and_bad_input(arm: Arm) -> None:
    far = pose_matrix([2.0, 0.0, 0.3], [1, 0, 0, 0])
    for method in ("arm_angle", "thesis", "numeric"):
        with pytest.raises(errors.Unreachable):
            arm.ik(far, method=method)
    Q, ok = arm.ik_batch(np.stack([far, arm.fk(np.full(7, 0.3))]))
    assert ok.tolist() == [False, True] and np.isnan(Q[0]).all()
    with pytest.raises(errors.InvalidInput):
        pose_matrix([0, 0, 0.5], [1, 1, 0, 0])  # non-unit quaternion
    with pytest.raises(errors.InvalidInput):
        arm.fk([0.0] * 6)
    with pytest.raises(errors.InvalidInput):
        arm.fk([0.0, np.nan, 0, 0, 0, 0, 0])
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(errors.InvalidInput):
        arm.ik(bad)
    nan_pose = arm.fk(np.zeros(7))
    nan_pose[0, 3] = np.nan
    with pytest.raises(errors.InvalidInput):
        arm.ik_batch(nan_pose[None])
    with pytest.raises(errors.InvalidParameter):
        arm.ik(arm.fk(np.zeros(7)), method="bogus")  # type: ignore[arg-type]
    with pytest.raises(errors.InvalidParameter):
        Arm.lwa3(tool_length=-0.1)


MALFORMED = {
    "truncated": "<robot name='x'><link name='a'/>",
    "no chain": "<robot name='x'><link name='a'/><link name='b'/></robot>",
    "unknown type": "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='floating'>"
    "<parent link='a'/><child link='b'/></joint></robot>",
    "loop": "<robot name='x'><link name='a'/><link name='b'/>"
    + "".join(
        f"<joint name='{n}' type='revolute'><parent link='a'/><child link='b'/><axis xyz='0 0 1'/>"
        "<limit lower='-1' upper='1' effort='1' velocity='1'/></joint>"
        for n in "jk"
    )
    + "</robot>",
    "missing link": "<robot name='x'><link name='a'/><joint name='j' type='revolute'><parent link='a'/>"
    "<child link='b'/><axis xyz='0 0 1'/><limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>",
}


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_malformed_urdf(name: str) -> None:
    with pytest.raises(errors.FileFormatError):
        Arm.from_urdf_string(MALFORMED[name], "a", "b")


def test_from_urdf_missing_file_and_link(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        Arm.from_urdf(tmp_path / "none.urdf")
    path = needs_data(LWA3_URDF)
    with pytest.raises(errors.InvalidParameter):
        Arm.from_urdf(path, "base_link", "no_such_link")


def test_general_urdf_chain_uses_numeric_ik() -> None:
    # A 3-DOF planar arm with a prismatic joint: no closed form, numeric IK.
    urdf = """<robot name='p'>
      <link name='base'/><link name='l1'/><link name='l2'/><link name='l3'/><link name='tip'/>
      <joint name='j1' type='revolute'><parent link='base'/><child link='l1'/><axis xyz='0 0 1'/>
        <limit lower='-3' upper='3' effort='1' velocity='1'/></joint>
      <joint name='j2' type='revolute'><parent link='l1'/><child link='l2'/><origin xyz='0.4 0 0'/>
        <axis xyz='0 0 1'/><limit lower='-2.5' upper='2.5' effort='1' velocity='1'/></joint>
      <joint name='j3' type='prismatic'><parent link='l2'/><child link='l3'/><origin xyz='0.3 0 0'/>
        <axis xyz='1 0 0'/><limit lower='0' upper='0.2' effort='1' velocity='1'/></joint>
      <joint name='t' type='fixed'><parent link='l3'/><child link='tip'/><origin xyz='0.05 0 0'/></joint>
    </robot>"""
    arm = Arm.from_urdf_string(urdf, "base", "tip")
    assert arm.n_joints == 3 and not arm.has_closed_form
    q = np.array([0.4, -0.9, 0.1])
    T = arm.fk(q)
    assert T[0, 3] == pytest.approx(0.4 * np.cos(0.4) + 0.45 * np.cos(-0.5))
    # Position-only reachable set is 3-D but the pose is 6-D: targets from FK are reachable.
    sol = arm.ik(T, q_ref=q + 0.1)
    np.testing.assert_allclose(arm.fk(sol), T, atol=1e-6)
    with pytest.raises(errors.InvalidParameter):
        arm.ik(T, method="arm_angle")


def test_pose_helpers_round_trip() -> None:
    rng = np.random.default_rng(8)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        p = rng.normal(size=3)
        T = pose_matrix(p, q)
        p2, q2 = pose_to_position_quaternion(T)
        np.testing.assert_allclose(p2, p)
        np.testing.assert_allclose(q2, q * np.sign(q[0]), atol=1e-12)


# -- paths --------------------------------------------------------------------------------------


def test_path_continuous_on_a_smooth_sweep(arm: Arm) -> None:
    s = np.linspace(0, 1, 500)[:, None]
    qa = np.array([0.2, 0.6, -0.3, 1.2, 0.4, -0.8, 0.3])
    qb = np.array([1.4, 1.2, 0.5, 0.4, -1.0, 1.1, -0.6])
    Ts = arm.fk_batch(qa + (qb - qa) * s)
    path = arm.ik_path(Ts, q_start=qa, dt=0.01)
    assert isinstance(path, JointPath) and path.continuous
    # Joint-space nearest arm angle: no more joint travel than the sweep the poses came from.
    travel = np.abs(np.diff(path.q, axis=0)).sum()
    assert travel <= 1.05 * np.abs(qb - qa).sum()
    dp, dr = pose_errors(arm.fk_batch(path.q), Ts)
    assert dp.max() < 1e-9 and dr.max() < 1e-7
    path.check()
    # An unreachable stretch is reported with NaN rows, and check() raises.
    broken = Ts.copy()
    broken[200:220, 0, 3] += 3.0
    path = arm.ik_path(broken, q_start=qa, dt=0.01)
    assert path.unreachable_stretches() == [(200, 220)]
    assert np.isnan(path.q[200:220]).all() and path.ok[:200].all() and path.ok[220:].all()
    with pytest.raises(errors.Unreachable):
        path.check()


@pytest.mark.parametrize(
    ("qa", "qb"),
    [
        ([0.2, 0.6, -0.3, 1.2, 0.4, -0.5, 0.3], [0.5, 0.8, 0.2, 1.0, -0.3, 0.5, -0.2]),  # wrist: q6 through 0
        ([0.2, -0.4, 0.3, 1.2, 0.4, 0.8, 0.3], [0.6, 0.5, -0.2, 1.0, -0.3, 0.9, -0.2]),  # shoulder: q2 through 0
        ([0.2, 0.6, 0.3, -0.4, 0.4, 0.8, 0.3], [0.6, 0.5, -0.2, 0.5, -0.3, 0.9, -0.2]),  # elbow stretched: q4 through 0
    ],
    ids=["wrist", "shoulder", "elbow"],
)
def test_path_continuous_through_singularities(qa: list[float], qb: list[float]) -> None:
    arm = Arm.lwa3(tool_length=0.1)
    s = np.linspace(0, 1, 400)[:, None]
    Ts = arm.fk_batch(np.array(qa) + (np.array(qb) - np.array(qa)) * s)
    path = arm.ik_path(Ts, q_start=qa, dt=0.01)
    assert path.continuous, path.discontinuities
    dp, dr = pose_errors(arm.fk_batch(path.q), Ts)
    assert dp.max() < 1e-6 and dr.max() < 1e-6


def test_path_reports_jumps(arm: Arm) -> None:
    qa = np.array([0.2, 0.6, -0.3, 1.2, 0.4, -0.8, 0.3])
    qb = np.array([-2.0, -1.0, 1.5, -1.0, 2.0, 1.0, -2.0])
    path = arm.ik_path(arm.fk_batch(np.stack([qa, qb])), q_start=qa, max_step=0.1)
    assert path.discontinuities.tolist() == [1]
    assert path.step_ratio[0] == pytest.approx(0.0, abs=1e-6) and path.step_ratio[1] > 1.0


def _demo_hand_poses() -> tuple[np.ndarray, float]:
    """Tool poses (N, 4, 4) of the reference demonstration (shared data: position in mm,
    orientation as axis + angle, dt 0.01 s), and its time step. The movement is placed in front
    of the arm at table height with the hand pointing down, as the executor does with a DMP
    rollout towards a perceived object."""
    csv = needs_data(DATA / "demos" / "demo_8d.csv")
    header = csv.read_text().splitlines()[0].strip().split(",")
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    col = {name: i for i, name in enumerate(header)}
    t = data[:, col["t"]]
    pos = data[:, [col["x"], col["y"], col["z"]]] / 1000.0
    axis = data[:, [col["ox"], col["oy"], col["oz"]]]
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = data[:, col["angle"]]
    K = np.zeros((len(data), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = axis[:, 2], -axis[:, 1], axis[:, 0]
    R = np.eye(3) + np.sin(angle)[:, None, None] * K + (1 - np.cos(angle))[:, None, None] * (K @ K)
    Ts = np.broadcast_to(np.eye(4), (len(data), 4, 4)).copy()
    Ts[:, :3, :3] = R
    Ts[:, :3, 3] = pos - pos.mean(axis=0) + np.array([0.40, -0.20, 0.10])
    Ts = Ts @ np.diag([1.0, -1.0, -1.0, 1.0])  # hand z down
    return Ts, float(np.median(np.diff(t)))


def test_path_on_reference_demonstration(arm: Arm) -> None:
    Ts, dt = _demo_hand_poses()
    path = arm.ik_path(Ts, dt=dt)
    assert path.continuous, (path.unreachable_stretches(), path.discontinuities)
    assert np.nanmax(path.step_ratio) < 1.0
    dp, dr = pose_errors(arm.fk_batch(path.q), Ts)
    assert dp.max() < 1e-9 and dr.max() < 1e-7
    # Starting from a given configuration: the first pose is solved next to it.
    q_start = path.q[0] + 0.01
    path2 = arm.ik_path(Ts, q_start=q_start, dt=dt)
    assert path2.continuous
    assert np.abs(path2.q[0] - q_start).max() < 0.02


def test_path_on_dmp_rollouts_of_reference_demonstration(arm: Arm) -> None:
    """The executor's case: a Cartesian DMP learned from the demonstration, rolled out to the
    demonstrated goal and to a moved goal, then solved into a joint path."""
    dmp_mod = pytest.importorskip("manualbot.dmp")
    csv = needs_data(DATA / "demos" / "demo_8d.csv")
    d = np.loadtxt(csv, delimiter=",", skiprows=1)
    t, P = d[:, 0], d[:, 1:4] / 1000.0
    axis = d[:, 4:7] / np.linalg.norm(d[:, 4:7], axis=1, keepdims=True)
    half = d[:, 7] / 2
    Q = np.c_[np.cos(half), axis * np.sin(half)[:, None]]
    dmp = dmp_mod.CartesianDMP(n_basis=50).fit(t, P, Q)
    place = np.array([0.40, -0.20, 0.10]) - P.mean(axis=0)
    for goal in (P[-1], P[-1] + np.array([-0.08, 0.10, -0.05])):
        r = dmp.rollout(goal=goal, dt=0.01)
        Ts = np.stack([pose_matrix(p + place, q) for p, q in zip(r.p, r.q, strict=True)])
        Ts = Ts @ np.diag([1.0, -1.0, -1.0, 1.0])  # hand z down
        path = arm.ik_path(Ts, dt=0.01)
        assert path.continuous, (path.unreachable_stretches(), path.discontinuities)
        dp, dr = pose_errors(arm.fk_batch(path.q), Ts)
        assert dp.max() < 1e-9 and dr.max() < 1e-7
        np.testing.assert_allclose(Ts[-1][:3, 3], goal + place, atol=1e-2)  # the rollout heads for the goal


# -- CLI ----------------------------------------------------------------------------------------


def test_cli_ik_json(capsys: pytest.CaptureFixture[str], arm: Arm) -> None:
    q = np.array([0.1, 0.5, -0.2, 1.0, 0.3, -0.7, 0.2])
    p, quat = pose_to_position_quaternion(arm.fk(q))
    args = ["ik", "--pose", *[repr(float(v)) for v in (*p, *quat)], "--json"]
    assert cli_main(args) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["ok"] is True and len(out["q"]) == 7
    np.testing.assert_allclose(arm.fk(out["q"]), arm.fk(q), atol=1e-9)
    assert out["position_error_m"] < 1e-9


def test_cli_ik_errors(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["ik", "--pose", "2", "0", "0.3", "1", "0", "0", "0", "--json"]) == 1
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["ok"] is False and out["error"] == "Unreachable"
    assert cli_main(["ik", "--pose", "0.4", "0", "0.5", "1", "1", "0", "0"]) == 1
    assert "InvalidInput" in capsys.readouterr().err
