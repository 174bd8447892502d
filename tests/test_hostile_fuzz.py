"""Fuzzing the public entry points and the file loaders of dmp, perception and kinematics.

* ``test_entry_points_*``: hypothesis draws hostile arguments (shapes, dtypes, NaN/inf, extreme
  magnitudes, negative and huge integers, strings, None) for every public function; anything
  but a result or a ``manualbot.errors`` exception fails the test.
* ``test_loader_mutations``: valid PCD, PLY, OBJ, STL, URDF, library JSON and object-database
  files, mutated (byte flips, insertions, deletions, truncation, hostile numbers spliced in,
  archive members rewritten); each load must give a result or a ``manualbot.errors``
  exception within 10 s.

CI runs a bounded number of cases; ``MB_FUZZ_EXAMPLES`` (hypothesis examples per entry point)
and ``MB_FUZZ_CASES`` (mutated files per loader) run them longer.
"""

from __future__ import annotations

import io
import json
import os
import random
import re
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from manualbot import perception as P
from manualbot.dmp import DMP, CartesianDMP, PrimitiveLibrary
from manualbot.errors import ManualbotError
from manualbot.kinematics import Arm, pose_matrix
from manualbot.perception import meshes as M
from manualbot.perception.database import ObjectDatabase

EXAMPLES = int(os.environ.get("MB_FUZZ_EXAMPLES", "60"))
CASES = int(os.environ.get("MB_FUZZ_CASES", "120"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=EXAMPLES <= 60,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large])

# -- hostile values -------------------------------------------------------------------------

HUGE_INTS = [-(2**70), -(2**63), -1, 0, 1, 2, 3, 2**31, 2**32 + 1, 2**63, 2**64, 10**30]
FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 5e-324, 1e-38, 1e30, 1e38, 3.5e38, 1e300, -1e300, float("nan"), float("inf")]),
    st.floats(min_value=1e-4, max_value=10.0),
)
INTS = st.one_of(st.sampled_from(HUGE_INTS), st.integers(min_value=-5, max_value=60))
JUNK = st.sampled_from([None, "abc", "", "1.5", b"\x00", [], [1, 2], {}, True, object(), complex(1, 2), [[1, 2], [3]]])
SCALAR = st.one_of(FLOATS, INTS, JUNK)
DTYPES = st.sampled_from([np.float32, np.float64, np.int64, np.uint8, np.bool_, np.float16, np.int8])


@st.composite
def arrays(draw: st.DrawFn, cols: int | None = 3, max_rows: int = 60) -> object:
    """An array of mostly the expected width, with hostile contents, or junk."""
    kind = draw(st.integers(0, 9))
    if kind == 0:
        return draw(JUNK)
    rows = draw(st.integers(0, max_rows))
    width = cols if cols is not None and kind < 8 else draw(st.integers(0, 5))
    shape: tuple[int, ...] = (rows, width) if kind != 9 else (rows,)
    dtype = draw(DTYPES)
    scale = draw(st.sampled_from([1.0, 1e-3, 1e3, 1e20, 1e38, 1e300]))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    with np.errstate(over="ignore", invalid="ignore"):
        a = (rng.standard_normal(shape) * scale).astype(dtype)
        if dtype in (np.float32, np.float64, np.float16) and a.size and draw(st.booleans()):
            idx = rng.integers(0, a.size, size=max(1, a.size // 10))
            a.flat[idx] = rng.choice([np.nan, np.inf, -np.inf], size=len(idx))
    if kind == 7 and a.ndim == 2:
        a = np.asfortranarray(a)[::2]  # non-contiguous
    return a


#: calls made by this module's fuzz (reported when ``MB_FUZZ_REPORT`` names a file)
CALLS = {"calls": 0, "errors": 0}


@pytest.fixture(scope="module", autouse=True)
def _report_calls() -> object:
    yield
    if os.environ.get("MB_FUZZ_REPORT"):
        Path(os.environ["MB_FUZZ_REPORT"]).write_text(json.dumps(CALLS))


def _call(fn: Callable[[], object]) -> None:
    """Run ``fn``: a result or a manualbot error are fine; anything else fails."""
    CALLS["calls"] += 1
    try:
        fn()
    except ManualbotError:
        CALLS["errors"] += 1


_DMP = DMP(3, 15).fit(np.linspace(0, 1, 60), np.stack([np.linspace(0, 1, 60)] * 3, axis=1) ** 2)
_ARM = Arm.lwa3()
_GOOD = np.random.default_rng(7).random((300, 3)).astype(np.float32)


# -- entry points: perception ----------------------------------------------------------------


@FUZZ
@given(arrays(), SCALAR, st.booleans())
def test_entry_points_voxel(points: object, size: object, inverse: bool) -> None:
    _call(lambda: P.voxel_down_sample(points, size, return_inverse=inverse))


@FUZZ
@given(arrays(), SCALAR, SCALAR, SCALAR, SCALAR)
def test_entry_points_plane(points: object, thr: object, iters: object, seed: object, prob: object) -> None:
    _call(lambda: P.segment_plane(points, thr, max_iterations=iters if isinstance(iters, int) and abs(iters) > 100 else 50, seed=seed, probability=prob))


@FUZZ
@given(arrays(), SCALAR, SCALAR, SCALAR)
def test_entry_points_clusters(points: object, tol: object, lo: object, hi: object) -> None:
    _call(lambda: P.euclidean_clusters(points, tol, min_size=lo, max_size=hi))


@FUZZ
@given(arrays(), st.one_of(st.none(), SCALAR), st.one_of(st.none(), SCALAR), arrays(cols=None, max_rows=4))
def test_entry_points_normals(points: object, radius: object, k: object, viewpoint: object) -> None:
    _call(lambda: P.estimate_normals(points, radius=radius, k=k, viewpoint=viewpoint if isinstance(viewpoint, np.ndarray) and viewpoint.size == 3 else (0, 0, 0)))


@FUZZ
@given(arrays(), arrays(), st.one_of(st.none(), arrays(cols=None, max_rows=4)))
def test_entry_points_descriptors(points: object, normals: object, centroid: object) -> None:
    _call(lambda: P.vfh(points, normals))
    _call(lambda: P.crh(points, normals, centroid))


@FUZZ
@given(arrays(cols=None), arrays(cols=None))
def test_entry_points_chi_squared(a: object, b: object) -> None:
    _call(lambda: P.chi_squared(a, b))


@FUZZ
@given(arrays(), st.one_of(arrays(), st.just(_GOOD)), SCALAR, st.sampled_from(["point_to_point", "point_to_plane", "generalized", "x", 3]),
       INTS, st.one_of(st.none(), arrays(cols=4, max_rows=5)))
def test_entry_points_icp(src: object, tgt: object, dist: object, method: object, iters: object, init: object) -> None:
    iters = iters if isinstance(iters, int) and (iters < 1 or iters > 10_000) else 20
    _call(lambda: P.icp(src, tgt, dist, method=method, max_iterations=iters, init=init))  # type: ignore[arg-type]


@FUZZ
@given(st.one_of(arrays(), st.just(_GOOD)), SCALAR, SCALAR, SCALAR, SCALAR)
def test_entry_points_segment_frame(cloud: object, voxel: object, tol: object, min_size: object, radius: object) -> None:
    _call(lambda: P.segment_frame(cloud, voxel_size=voxel, cluster_tolerance=tol, min_cluster_size=min_size, normal_radius=radius, plane_max_iterations=50))


@FUZZ
@given(arrays(cols=None, max_rows=40), SCALAR, SCALAR, SCALAR)
def test_entry_points_cloud(depth: object, fx: object, width: object, height: object) -> None:
    _call(lambda: P.from_depth(depth, fx, 500.0, 10.0, 10.0))
    _call(lambda: P.PointCloud(_GOOD[:12], width=width, height=height))


# -- entry points: meshes and scanning -------------------------------------------------------


@FUZZ
@given(SCALAR, SCALAR, SCALAR, st.sampled_from([M.cup, M.can, M.bottle]))
def test_entry_points_meshes(radius: object, height: object, segments: object, make: Callable[..., object]) -> None:
    seg = segments if not isinstance(segments, int) or segments < 3 or segments > 4096 else 8
    _call(lambda: make(radius=radius, height=height, segments=seg))


@FUZZ
@given(arrays(max_rows=12), arrays(max_rows=12), SCALAR, SCALAR)
def test_entry_points_scan(vertices: object, faces: object, views: object, radius: object) -> None:
    v = views if not isinstance(views, int) or views < 1 or views > 10_000 else 2
    _call(lambda: M.sphere_viewpoints(v, radius))
    small = M.Camera(width=32, height=24, fx=30.0, fy=30.0, cx=16.0, cy=12.0)
    _call(lambda: M.virtual_scan(M.Mesh(vertices, faces), 2, camera=small))  # type: ignore[arg-type]


# -- entry points: DMP ------------------------------------------------------------------------


@FUZZ
@given(SCALAR, SCALAR, st.sampled_from(["pastor", "ijspeert", "x", 1]), SCALAR, arrays(cols=None))
def test_entry_points_dmp(n_dims: object, n_basis: object, formulation: object, K: object, Y: object) -> None:
    def run() -> None:
        d = DMP(n_dims, n_basis, formulation, K)  # type: ignore[arg-type]
        d.fit(np.linspace(0, 1, len(Y)) if isinstance(Y, np.ndarray) and Y.ndim else Y, Y)  # type: ignore[arg-type]
    _call(run)


@FUZZ
@given(st.one_of(st.none(), arrays(cols=None, max_rows=4)), st.one_of(st.none(), SCALAR), st.one_of(st.none(), SCALAR), SCALAR,
       st.one_of(st.none(), arrays(max_rows=8)), SCALAR)
def test_entry_points_rollout(goal: object, tau: object, dt: object, tail: object, obstacles: object, gamma: object) -> None:
    g = goal.reshape(-1) if isinstance(goal, np.ndarray) else goal
    _call(lambda: _DMP.rollout(goal=g, tau=tau, dt=dt, tail=tail, obstacles=obstacles, gamma=gamma))
    _call(lambda: _DMP.rollout_batch(goal if goal is not None else np.ones((1, 3)), tau=tau, dt=dt))
    _call(lambda: _DMP.start_execution(goal=g, tau=tau).run(dt, 5 if isinstance(tail, float) else tail))
    _call(lambda: _DMP.forcing(goal))


@FUZZ
@given(st.recursive(st.one_of(SCALAR, st.text(max_size=5)), lambda c: st.one_of(st.lists(c, max_size=4), st.dictionaries(st.sampled_from(
    ["n_dims", "n_basis", "formulation", "K", "D", "alpha", "goal_alpha", "weights", "start", "goal", "tau", "dt", "kind", "position",
     "orientation_weights", "q_start", "q_goal", "format", "version", "primitives", "label", "dmp", "meta"]), c, max_size=8)), max_leaves=20))
def test_entry_points_from_dict(d: object) -> None:
    _call(lambda: DMP.from_dict(d))  # type: ignore[arg-type]
    _call(lambda: CartesianDMP.from_dict(d))  # type: ignore[arg-type]
    _call(lambda: PrimitiveLibrary.from_dict(d))


# -- entry points: kinematics -----------------------------------------------------------------


@FUZZ
@given(arrays(cols=None, max_rows=9), arrays(cols=4, max_rows=5), SCALAR, st.sampled_from(["auto", "numeric", "arm_angle", "thesis", "x", None]))
def test_entry_points_kinematics(q: object, T: object, tool: object, method: object) -> None:
    qq = q.reshape(-1) if isinstance(q, np.ndarray) else q
    _call(lambda: _ARM.fk(qq))
    _call(lambda: _ARM.arm_angle(qq))
    _call(lambda: _ARM.jacobian(qq))
    _call(lambda: _ARM.ik(T, method=method))  # type: ignore[arg-type]
    _call(lambda: _ARM.ik_path(np.stack([T, T]) if isinstance(T, np.ndarray) else T, dt=tool))
    _call(lambda: Arm.lwa3(tool))
    _call(lambda: pose_matrix(qq, T))


# -- loaders: mutation fuzz --------------------------------------------------------------------

HOSTILE_TOKENS = [b"-1", b"0", b"99999999999999999999", b"4294967296", b"nan", b"inf", b"-inf", b"1e309", b"1.5", b"\xff",
                  b"\x00", b"{", b"[", b'"', b"<a>" * 50, b"[" * 200, b"</robot>", b"\n", b"end_header\n", b"DATA ascii\n"]


def _mutate(rng: random.Random, data: bytes) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randint(1, 6)):
        op = rng.randrange(6)
        i = rng.randrange(len(b) + 1)
        if op == 0 and b:
            b[min(i, len(b) - 1)] = rng.randrange(256)
        elif op == 1:
            b[i:i] = rng.choice(HOSTILE_TOKENS)
        elif op == 2 and b:
            del b[i:i + rng.randint(1, 16)]
        elif op == 3:
            del b[i:]
        elif op == 4:
            # replace a number with a hostile one
            nums = [m.span() for m in re.finditer(rb"-?\d+(\.\d+)?(e-?\d+)?", bytes(b))]
            if nums:
                s, e = rng.choice(nums)
                b[s:e] = rng.choice(HOSTILE_TOKENS[:9])
        else:
            j = rng.randrange(len(b) + 1)
            b[i:i] = b[j:j + rng.randint(1, 64)]  # duplicate a chunk
    return bytes(b)


def _seed_files(tmp: Path) -> dict[str, tuple[bytes, Callable[[Path], object]]]:
    cloud = P.PointCloud(_GOOD[:40], colors=np.full((40, 3), 200, np.uint8), normals=np.tile(np.float32([0, 0, 1]), (40, 1)))
    seeds: dict[str, tuple[bytes, Callable[[Path], object]]] = {}
    for data in ("ascii", "binary", "binary_compressed"):
        P.write_pcd(tmp / f"s_{data}.pcd", cloud, data=data)  # type: ignore[arg-type]
        seeds[f"{data}.pcd"] = ((tmp / f"s_{data}.pcd").read_bytes(), P.read_pcd)
    for data in ("ascii", "binary"):
        P.write_ply(tmp / f"s_{data}.ply", cloud, data=data)  # type: ignore[arg-type]
        seeds[f"{data}.ply"] = ((tmp / f"s_{data}.ply").read_bytes(), P.read_ply)
    small = M.can(segments=6)
    for ext in ("obj", "stl", "ply"):
        M.write_mesh(tmp / f"m.{ext}", small)
        seeds[f"mesh.{ext}"] = ((tmp / f"m.{ext}").read_bytes(), M.read_mesh)
    ascii_stl = "solid x\n" + "".join(
        "facet normal 0 0 1\nouter loop\n" + "".join(f"vertex {a:.3f} {b:.3f} {c:.3f}\n" for a, b, c in small.vertices[f]) + "endloop\nendfacet\n"
        for f in small.faces) + "endsolid x\n"
    seeds["ascii.stl"] = (ascii_stl.encode(), M.read_mesh)
    urdf = ('<?xml version="1.0"?><robot name="r"><link name="base_link"/><link name="l1"/><link name="tool0"/>'
            '<joint name="j1" type="revolute"><parent link="base_link"/><child link="l1"/><origin xyz="0 0 0.1" rpy="0 0 0"/>'
            '<axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>'
            '<joint name="j2" type="prismatic"><parent link="l1"/><child link="tool0"/><origin xyz="0.2 0 0" rpy="0 1.57 0"/>'
            '<axis xyz="1 0 0"/><limit lower="0" upper="0.5" velocity="1" effort="1"/></joint></robot>')
    seeds["arm.urdf"] = (urdf.encode(), lambda p: Arm.from_urdf(p))
    lib = PrimitiveLibrary()
    lib.add("reach", DMP(3, 6).fit(np.linspace(0, 1, 30), np.stack([np.linspace(0, 1, 30)] * 3, axis=1)))
    cart = CartesianDMP(5).fit(np.linspace(0, 1, 30), np.stack([np.linspace(0, 1, 30)] * 3, axis=1), np.tile([1.0, 0, 0, 0], (30, 1)))
    lib.add("pose", cart)
    lib.save(tmp / "lib.json")
    seeds["library.json"] = ((tmp / "lib.json").read_bytes(), PrimitiveLibrary.load)
    db = ObjectDatabase()
    rng = np.random.default_rng(8)
    db.add_view("thing", np.c_[rng.random((400, 2)) * 0.1, 0.6 + 0.01 * rng.random(400)].astype(np.float32))
    db.save(tmp / "db.npz")
    seeds["objects.npz"] = ((tmp / "db.npz").read_bytes(), ObjectDatabase.load)
    return seeds


def _mutate_archive(rng: random.Random, data: bytes) -> bytes:
    """Rewrite one member of an .npz: its array mutated (shape, dtype, values) or its bytes."""
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    name = rng.choice(sorted(members))
    if name == "meta.npy" and rng.random() < 0.7:
        meta = json.loads(bytes(np.load(io.BytesIO(members[name]))).decode())
        key = rng.choice(sorted(meta))
        meta[key] = rng.choice([None, -1, 10**20, "abc", [], {}, 1.5, [1] * 3, {"voxel_size": "x"}, meta[key]])
        members[name] = _npy(np.frombuffer(json.dumps(meta).encode(), np.uint8))
    elif rng.random() < 0.5:
        a = np.load(io.BytesIO(members[name]))
        choice = rng.randrange(4)
        if choice == 0:
            a = a.reshape(-1)[: max(0, a.size - rng.randint(1, 5))]
        elif choice == 1 and a.dtype.kind == "f":
            a = a.copy()
            a.flat[rng.randrange(max(a.size, 1)) if a.size else 0:][:1] = rng.choice([np.nan, np.inf, -1e30, -1.0])
        elif choice == 2:
            a = a.astype(rng.choice([np.int8, np.float16, np.complex64, np.uint64]))
        else:
            a = np.zeros((rng.randint(0, 3),) * rng.randint(1, 4))
        members[name] = _npy(a)
    else:
        members[name] = _mutate(rng, members[name])
    if rng.random() < 0.2:
        members[f"extra{rng.randrange(9)}.npy"] = _npy(np.zeros(rng.randint(0, 1000)))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zf:
        for n, b in members.items():
            zf.writestr(n, b)
    return out.getvalue()


def _npy(a: np.ndarray) -> bytes:
    b = io.BytesIO()
    np.save(b, a, allow_pickle=False)
    return b.getvalue()


def run_loader_mutations(tmp: Path, cases: int, seed: int = 0) -> dict[str, int]:
    """``cases`` mutated files per seed file; returns how many were loaded (not refused)."""
    rng = random.Random(seed)
    loaded: dict[str, int] = {}
    for name, (data, load) in _seed_files(tmp).items():
        loaded[name] = 0
        target = tmp / f"fuzz_{name}"
        for _ in range(cases):
            mutated = _mutate_archive(rng, data) if name.endswith(".npz") and rng.random() < 0.6 else _mutate(rng, data)
            target.write_bytes(mutated)
            t0 = time.perf_counter()
            try:
                load(target)
                loaded[name] += 1
            except ManualbotError:
                pass
            except Exception as err:  # noqa: BLE001 - reported with the input that caused it
                keep = tmp.parent / f"crash_{name}"
                keep.write_bytes(mutated)
                raise AssertionError(f"{name}: {type(err).__name__}: {err} (input kept in {keep})") from err
            elapsed = time.perf_counter() - t0
            assert elapsed < 10.0, f"{name}: {elapsed:.1f} s for one mutated file"
    return loaded


def test_loader_mutations(tmp_path: Path) -> None:
    loaded = run_loader_mutations(tmp_path, CASES)
    # the mutations must not all be refused: some still parse (a fuzz that only ever hits the
    # first check would test nothing)
    assert sum(loaded.values()) > 0, loaded


@pytest.mark.parametrize("name", ["ascii.pcd", "binary_compressed.pcd", "ascii.ply", "mesh.obj", "arm.urdf", "library.json", "objects.npz"])
def test_unmutated_seeds_load(tmp_path: Path, name: str) -> None:
    data, load = _seed_files(tmp_path)[name]
    p = tmp_path / f"seed_{name}"
    p.write_bytes(data)
    load(p)


# -- entry points: the rest of the surface ----------------------------------------------------

_CART = CartesianDMP(8).fit(np.linspace(0, 1, 40), np.stack([np.linspace(0, 1, 40)] * 3, axis=1), np.tile([1.0, 0, 0, 0], (40, 1)))


@FUZZ
@given(arrays(cols=7, max_rows=6), arrays(cols=4, max_rows=8), SCALAR)
def test_entry_points_kinematics_batch(Q: object, T: object, tol: object) -> None:
    Ts = T.reshape(-1, 4, 4) if isinstance(T, np.ndarray) and T.size % 16 == 0 else T
    _call(lambda: _ARM.fk_batch(Q))
    _call(lambda: _ARM.ik_batch(Ts))
    _call(lambda: _ARM.thesis_branches(T))
    _call(lambda: _ARM.link_frames(Q[0] if isinstance(Q, np.ndarray) and len(Q) else Q))
    _call(lambda: _ARM.within_limits(Q[0] if isinstance(Q, np.ndarray) and len(Q) else Q, tol))  # type: ignore[arg-type]


@FUZZ
@given(st.one_of(st.none(), arrays(cols=None, max_rows=5)), st.lists(st.one_of(st.none(), SCALAR), max_size=3), SCALAR, SCALAR)
def test_entry_points_sequences(start: object, taus: list, dt: object, q: object) -> None:
    s = start.reshape(-1) if isinstance(start, np.ndarray) else start
    _call(lambda: __import__("manualbot.dmp", fromlist=["DMPSequence"]).DMPSequence([_DMP, _DMP]).rollout(s, taus=taus, dt=dt if isinstance(dt, float) and dt > 1e-3 else 0.01))
    _call(lambda: _CART.rollout(start=s, q_goal=s, tau=q if isinstance(q, float) and 0.01 < q < 50 else None))


@FUZZ
@given(arrays(max_rows=30), arrays(cols=4, max_rows=5), arrays(cols=None, max_rows=100), SCALAR)
def test_entry_points_recognition_parts(points: object, pose: object, hist: object, radius: object) -> None:
    from manualbot.perception import recognition as R

    _call(lambda: R.crh_rolls(hist, hist))
    _call(lambda: M.Mesh(points, points).transformed(pose))  # type: ignore[arg-type]
    _call(lambda: M.look_at(hist, points))  # type: ignore[arg-type]
    db = ObjectDatabase()
    _call(lambda: db.add_view("x", points, view_pose=pose))  # type: ignore[arg-type]
