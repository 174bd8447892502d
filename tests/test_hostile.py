"""Issue 16 regressions: every hostile input of the issue (within dmp, perception, kinematics,
learn and the tracker's calibration) gives a typed ``manualbot.errors`` exception or the right
answer — never a segfault, an abort, a panic, a hang, a raw Python error or a silent wrong
result. Each test names the reproduction it keeps fixed."""

from __future__ import annotations

import io
import json
import os
import threading
import zipfile
from pathlib import Path

import numpy as np
import pytest

from manualbot import _core, limits
from manualbot import perception as P
from manualbot.dmp import DMP, PrimitiveLibrary
from manualbot.errors import (
    FileFormatError,
    InternalError,
    InvalidInput,
    InvalidParameter,
    LibraryFormatError,
    ManualbotError,
    NotFound,
)
from manualbot.kinematics import Arm
from manualbot.perception import meshes as M
from manualbot.perception.database import ObjectDatabase
from manualbot.perception.recognition import recognize
from conftest import in_ci


def _fitted(n_dims: int = 3) -> DMP:
    t = np.linspace(0, 1, 101)
    Y = np.stack([(j + 1) * t * t * (3 - 2 * t) for j in range(n_dims)], axis=1)
    return DMP(n_dims, 20).fit(t, Y)


# -- limits policy --------------------------------------------------------------------------


def test_rust_and_python_limits_agree() -> None:
    rust = _core.limits()
    assert rust, "the extension reports no limits"
    for name, value in rust.items():
        assert getattr(limits, name) == value, name


def test_conversions_refuse_what_would_overflow_or_lie() -> None:
    for bad in (-1, 10**30, 1.5, float("nan"), "3", None, True):
        with pytest.raises(InvalidParameter):
            limits.count("n", bad, 100)
    assert limits.count("n", 50.0, 100) == 50
    for bad in ("abc", None, float("nan"), float("inf"), 10**400, [1.0]):
        with pytest.raises(InvalidParameter):
            limits.real("x", bad)
    with pytest.raises(InvalidInput):
        limits.array("p", [[1, 2], [3]], np.float32)
    with pytest.raises(InvalidInput):
        limits.array("p", np.array([1e300]), np.float32)


# -- sizes that aborted the interpreter ------------------------------------------------------


def test_size_aborts_are_parameter_errors() -> None:
    pts = np.random.default_rng(0).random((200, 3)).astype(np.float32)
    with pytest.raises(InvalidParameter, match="limit"):
        P.estimate_normals(pts, k=10**10)
    with pytest.raises(InvalidParameter, match="limit"):
        DMP(3, 10**6)
    dmp = _fitted()
    with pytest.raises(InvalidParameter, match="limit"):
        dmp.rollout(tau=1e6, dt=0.01)
    with pytest.raises(InvalidParameter, match="limit"):
        dmp.rollout_batch(np.ones((4, 3)), dt=1e-7)
    with pytest.raises(InvalidParameter, match="limit"):
        dmp.start_execution().run(0.01, 10**8)
    with pytest.raises(InvalidParameter, match="limit"):
        M.virtual_scan(M.can(), 10**7)
    with pytest.raises(InvalidParameter, match="limit"):
        M.cup(segments=10**7)
    # within the limits the same calls still work
    assert len(dmp.start_execution().run(0.01, 10).t) == 10
    assert len(dmp.rollout(tau=2.0, dt=0.01)) == 201


def test_library_json_with_a_huge_n_basis(tmp_path: Path) -> None:
    p = tmp_path / "lib.json"
    d = {"format": "manualbot.primitive_library", "version": 1, "primitives": [
        {"label": "x", "dmp": {"kind": "dmp", "n_dims": 3, "n_basis": 1000000000, "formulation": "pastor", "K": 100.0,
                               "D": 20.0, "alpha": 4.6, "goal_alpha": 4.0, "weights": None, "start": [], "goal": [], "tau": 0, "dt": 0}}]}
    p.write_text(json.dumps(d))
    assert p.stat().st_size < 400
    with pytest.raises(LibraryFormatError, match="n_basis"):
        PrimitiveLibrary.load(p)
    d["primitives"][0]["dmp"]["n_basis"] = 1.5
    p.write_text(json.dumps(d))
    with pytest.raises(LibraryFormatError, match="n_basis"):
        PrimitiveLibrary.load(p)


@pytest.mark.parametrize("text", ["[" * 100000 + "]" * 100000, '{"a":' * 50000 + "1" + "}" * 50000])
def test_deeply_nested_library_json(tmp_path: Path, text: str) -> None:
    p = tmp_path / "deep.json"
    p.write_text(text)
    with pytest.raises(LibraryFormatError, match="deeper"):
        PrimitiveLibrary.load(p)


@pytest.mark.parametrize("payload", [b"", b"\xff\xfe\x00", b"[1, 2", b'{"format": "manualbot.primitive_library", "version": 1, "primitives": "x"}',
                                     b'{"format": "manualbot.primitive_library", "version": 1, "primitives": [{"label": 3}]}', b"NaN"])
def test_library_garbage_is_a_format_error(tmp_path: Path, payload: bytes) -> None:
    p = tmp_path / "lib.json"
    p.write_bytes(payload)
    with pytest.raises(LibraryFormatError):
        PrimitiveLibrary.load(p)


def test_library_missing_label_is_a_typed_key_error() -> None:
    with pytest.raises(NotFound) as e:
        PrimitiveLibrary().get("nope")
    assert isinstance(e.value, KeyError)


# -- segfault, hang ---------------------------------------------------------------------------


def test_deep_urdf_is_refused_not_a_segfault(tmp_path: Path) -> None:
    text = '<robot name="r">' + "<a>" * 15000 + "</a>" * 15000 + '<link name="base_link"/></robot>'
    with pytest.raises(FileFormatError, match="deeper"):
        Arm.from_urdf_string(text)
    f = tmp_path / "deep.urdf"
    f.write_text(text)
    with pytest.raises(FileFormatError, match="deeper"):
        Arm.from_urdf(f)
    with pytest.raises(FileFormatError):
        Arm.from_urdf(tmp_path)  # a folder
    with pytest.raises((FileFormatError, InvalidInput)):
        Arm.from_urdf_string("<robot>\ud800</robot>")


def test_recognition_iterations_are_bounded() -> None:
    db = ObjectDatabase()
    cloud = np.random.default_rng(1).random((500, 3)).astype(np.float32)
    for search in ({"coarse_iterations": 10**9}, {"fine_points": -1}, {"per_object": "many"}, {"parallel": 3}):
        with pytest.raises(InvalidParameter):
            recognize(cloud, db, search=search)


# -- panic, silently wrong --------------------------------------------------------------------


def test_extreme_coordinates_cluster_correctly() -> None:
    far = np.float32([[0, 0, 0], [1e30, -1e30, 1e38]])
    clusters = P.euclidean_clusters(far, 0.02, min_size=1)
    assert sorted(c.tolist() for c in clusters) == [[0], [1]]
    many = np.float32([[1e30, 0, 0], [2e30, 0, 0], [1e30, 0, 0], [-3.4e38, 3.4e38, 0]])
    assert sorted(c.tolist() for c in P.euclidean_clusters(many, 0.02, min_size=1)) == [[0, 2], [1], [3]]


def test_far_points_never_share_a_voxel() -> None:
    with pytest.raises(InvalidParameter, match="too small"):
        P.voxel_down_sample(np.float32([[1e30, 0, 0], [2e30, 0, 0]]), 0.01)
    assert len(P.voxel_down_sample(np.float32([[1e15, 0, 0], [2e15, 0, 0]]), 0.01)) == 2


def test_bad_histograms_are_refused() -> None:
    nan = np.full(308, np.nan, np.float32)
    ones = np.ones(308, np.float32)
    for a in (nan, -ones):
        with pytest.raises(InvalidInput):
            P.chi_squared(a, ones)
    db = ObjectDatabase()
    db.vfh = np.abs(np.random.default_rng(2).random((5, 308))).astype(np.float32)
    db.labels = ["a"] * 5
    with pytest.raises(InvalidInput):
        db.knn(-ones, metric="hellinger")
    assert P.chi_squared(ones, ones) == 0.0


def test_arm_angle_of_nan_raises() -> None:
    arm = Arm.lwa3()
    with pytest.raises(InvalidInput):
        arm.arm_angle(np.full(7, np.nan))


def test_icp_init_must_be_rigid() -> None:
    pts = np.random.default_rng(3).random((300, 3)).astype(np.float32)
    for init in (5 * np.eye(4), np.full((4, 4), np.nan), np.eye(3)):
        with pytest.raises(InvalidInput):
            P.icp(pts, pts, 0.05, method="point_to_point", init=init)
    assert P.icp(pts, pts, 0.05, method="point_to_point", init=np.eye(4)).fitness == pytest.approx(1.0)


def test_many_obstacles_are_refused_and_divergence_reported() -> None:
    dmp = _fitted()
    with pytest.raises(InvalidParameter, match="limit"):
        dmp.rollout(obstacles=np.random.default_rng(4).random((100_000, 3)))
    obstacles = np.linspace([0.001, 0, -0.001], [1.001, 2, 2.999], 1000)
    with pytest.raises(InvalidParameter, match="diverged"):
        dmp.rollout(obstacles=obstacles, gamma=1e9)
    with pytest.raises(InvalidParameter, match="diverged"):
        dmp.start_execution(obstacles=obstacles, gamma=1e9).run(0.01, 100)
    # the same obstacles with the standard gain steer without blowing up
    assert np.abs(dmp.rollout(obstacles=obstacles).y).max() < 10


def test_calibrate_box_outside_the_image_is_refused() -> None:
    from manualbot.tracking.recording import Intrinsics
    from manualbot.tracking.tracker import GloveTracker

    tracker = GloveTracker(Intrinsics(500.0, 500.0, 31.5, 23.5, 64, 48))
    rgb = np.zeros((48, 64, 3), np.uint8)
    rgb[10:20, 10:20] = (0, 0, 255)
    before = tracker.colors["B"]
    for box in ((-10, -10, 5, 5), (100, 100, 5, 5), (0, 0, -5, 5), (0, 0, 5)):
        with pytest.raises(InvalidInput):
            tracker.calibrate(rgb, {"B": box})
    assert tracker.colors["B"] == before
    learned = tracker.calibrate(rgb, {"B": (8, 8, 10, 10)})  # partly over the blue patch
    assert learned["B"] is tracker.colors["B"]


# -- object database: read only what is needed ------------------------------------------------


def _small_db() -> ObjectDatabase:
    db = ObjectDatabase()
    rng = np.random.default_rng(5)
    pts = np.c_[rng.random((800, 2)) * 0.1, 0.6 + 0.01 * rng.random(800)].astype(np.float32)
    db.add_view("thing", pts)
    return db


def test_database_reads_only_its_members(tmp_path: Path) -> None:
    p = tmp_path / "db.npz"
    _small_db().save(p)
    # an extra member that would decompress to 2 GB is never touched
    with zipfile.ZipFile(p, "a") as zf:
        info = zipfile.ZipInfo("extra.npy")
        info.compress_type = zipfile.ZIP_DEFLATED
        with zf.open(info, "w", force_zip64=True) as fh:
            header = io.BytesIO()
            np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": (1 << 28,)})
            fh.write(header.getvalue())
            block = bytes(1 << 20)
            for _ in range(64):  # 64 MiB of zeros, a few hundred KB compressed
                fh.write(block)
    assert p.stat().st_size < 4 << 20
    db = ObjectDatabase.load(p)
    assert len(db) == 1


def test_database_lies_are_format_errors(tmp_path: Path) -> None:
    good = tmp_path / "good.npz"
    _small_db().save(good)
    with zipfile.ZipFile(good) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    meta = json.loads(bytes(np.load(io.BytesIO(members["meta.npy"]))).decode())

    def write(name: str, changed: dict[str, bytes]) -> Path:
        out = tmp_path / name
        with zipfile.ZipFile(out, "w") as zf:
            for n, data in {**members, **changed}.items():
                zf.writestr(n, data)
        return out

    def npy(a: np.ndarray) -> bytes:
        b = io.BytesIO()
        np.save(b, a)
        return b.getvalue()

    cases = [
        write("nometa.npz", {"meta.npy": npy(np.zeros(3))}),
        write("settings.npz", {"meta.npy": npy(np.frombuffer(json.dumps({**meta, "settings": {**meta["settings"], "voxel_size": "abc"}}).encode(), np.uint8))}),
        write("labels.npz", {"meta.npy": npy(np.frombuffer(json.dumps({**meta, "labels": "xy"}).encode(), np.uint8))}),
        write("shape.npz", {"vfh.npy": npy(np.zeros((1, 7), np.float32))}),
        write("nan.npz", {"centroids.npy": npy(np.full((1, 3), np.nan))}),
        write("negative.npz", {"vfh.npy": npy(-np.ones((1, 308), np.float32))}),
        write("pickle.npz", {"crh.npy": npy(np.array([{"a": 1}, None], dtype=object))}),
        write("lying.npz", {"crh.npy": b"\x93NUMPY\x01\x00v\x00{'descr': '<f8', 'fortran_order': False, 'shape': (100000000000,), }" + b" " * 38 + b"\n"}),
    ]
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    cases += [truncated, tmp_path]
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    cases.append(empty)
    for path in cases:
        with pytest.raises(LibraryFormatError):
            ObjectDatabase.load(path)


# -- atomic writes -----------------------------------------------------------------------------


def test_writers_are_atomic_and_leave_nothing_behind(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pts = np.random.default_rng(6).random((50, 3)).astype(np.float32)
    targets = {
        "a.pcd": lambda p: P.write_pcd(p, pts),
        "a.ply": lambda p: P.write_ply(p, pts),
        "a.obj": lambda p: M.write_mesh(p, M.can()),
        "a.stl": lambda p: M.write_mesh(p, M.can()),
        "lib.json": lambda p: (lambda lib: (lib.add("x", _fitted()), lib.save(p)))(PrimitiveLibrary()),
        "t.csv": lambda p: _fitted().rollout().to_csv(p),
        "db.npz": lambda p: _small_db().save(p),
    }
    for name, write in targets.items():
        p = tmp_path / name
        write(p)
        good = p.read_bytes()

        def fail(*args: object, **kwargs: object) -> None:
            raise OSError(28, "No space left on device")

        monkeypatch.setattr(os, "replace", fail)
        with pytest.raises(OSError):
            write(p)
        monkeypatch.undo()
        assert p.read_bytes() == good, name
    assert sorted(f.name for f in tmp_path.iterdir()) == sorted(targets), "temporary files left behind"


def test_two_library_writers_do_not_collide(tmp_path: Path) -> None:
    lib = PrimitiveLibrary()
    lib.add("x", _fitted())
    p = tmp_path / "lib.json"
    errors: list[BaseException] = []

    def work() -> None:
        try:
            for _ in range(20):
                lib.save(p)
                assert len(PrimitiveLibrary.load(p)) == 1
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert [f.name for f in tmp_path.iterdir()] == ["lib.json"]


# -- threads -----------------------------------------------------------------------------------


def test_fit_and_rollout_from_two_threads() -> None:
    dmp = _fitted()
    t = np.linspace(0, 1, 20001)
    Y = np.stack([np.sin(t), np.cos(t), t], axis=1)
    errors: list[BaseException] = []
    stop = threading.Event()

    def roll() -> None:
        try:
            while not stop.is_set():
                assert dmp.rollout().y.shape[1] == 3
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    th = threading.Thread(target=roll)
    th.start()
    for _ in range(20):
        dmp.fit(t, Y)
    stop.set()
    th.join()
    assert not errors, errors


# -- raw exceptions ----------------------------------------------------------------------------


@pytest.mark.parametrize("call", [
    lambda: P.segment_plane(np.zeros((10, 3)), 0.01, max_iterations=-1),
    lambda: P.segment_plane(np.zeros((10, 3)), 0.01, seed=-1),
    lambda: P.segment_plane(np.zeros((10, 3)), 0.01, seed=2**70),
    lambda: P.euclidean_clusters(np.zeros((10, 3)), 0.02, min_size=-1),
    lambda: P.estimate_normals(np.zeros((10, 3)), k=-3),
    lambda: P.voxel_down_sample(np.zeros((10, 3)), "abc"),
    lambda: P.voxel_down_sample([["a", "b", "c"]], 0.1),
    lambda: P.segment_frame(np.zeros((10, 3)), min_cluster_size=10**30),
    lambda: M.sphere_viewpoints(-1, 1.0),
    lambda: M.Mesh(np.zeros((3, 3)), np.array([[0, 1, 10**20]], dtype=object)),
    lambda: M.scan_poses(M.can(), np.eye(3)),
    lambda: DMP("3", 10),
    lambda: DMP(3, 10, K="stiff"),
    lambda: _fitted().rollout(tau="1"),
    lambda: _fitted().rollout(goal=[1, 2]),
    lambda: _fitted().fit_many("text"),
    lambda: DMP.from_dict({"n_dims": 1.5}),
    lambda: DMP.from_dict("x"),
    lambda: Arm.lwa3().ik(np.full((4, 4), np.nan)),
    lambda: Arm.lwa3().fk([10**400] * 7),
    lambda: Arm.from_urdf_string(b"<robot/>"),  # type: ignore[arg-type]
])
def test_raw_exceptions_are_manualbot_errors(call) -> None:  # noqa: ANN001
    with pytest.raises(ManualbotError):
        call()


def test_mesh_files_that_lie(tmp_path: Path) -> None:
    cases = {
        "big.ply": b"ply\nformat ascii 1.0\nelement vertex 100000000000000000000\nproperty float x\nend_header\n",
        "neg.ply": b"ply\nformat binary_little_endian 1.0\nelement vertex -1\nproperty float x\nend_header\n",
        "face.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 100000000000000000000\n",
        "type.ply": b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty quad x\nend_header\n",
        "short.stl": b"\x00" * 80 + (10**6).to_bytes(4, "little"),
        "nan.obj": b"v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    }
    for name, data in cases.items():
        p = tmp_path / name
        p.write_bytes(data)
        with pytest.raises(FileFormatError):
            M.read_mesh(p)
    with pytest.raises(FileFormatError):
        M.read_mesh(tmp_path)


def test_a_panic_becomes_internal_error() -> None:
    if not _core._TEST_HOOKS:
        reason = "manualbot._core was built without the test-hooks feature (./dev.sh test builds with it)"
        if in_ci():
            pytest.fail(reason + "; CI must run every test", pytrace=False)
        pytest.skip(reason)
    with pytest.raises(InternalError, match="boom"):
        _core._test_panic("boom")


def test_devices_and_folders_are_not_read_forever(tmp_path: Path) -> None:
    for reader in (P.read_pcd, P.read_ply):
        with pytest.raises(FileFormatError):
            reader("/dev/zero")
        with pytest.raises(FileFormatError):
            reader(tmp_path)
    with pytest.raises(LibraryFormatError):
        PrimitiveLibrary.load("/dev/zero")
    with pytest.raises(FileFormatError):
        M.read_mesh("/dev/zero")
