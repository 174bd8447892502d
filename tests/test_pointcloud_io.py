"""PCD/PLY reading and writing, clouds from depth, and clear errors on malformed files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from manualbot import perception as P
from manualbot.errors import FileFormatError, InvalidInput, InvalidParameter
from conftest import DATA as DATA_ROOT
from conftest import missing_reason

DATA = DATA_ROOT / "pointclouds"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=missing_reason(DATA))

# name -> (points, finite points, organized)
FILES = {
    "milk_cartoon_all_small_clorox.pcd": (307200, 241407, True),
    "milk.pcd": (13704, 13704, False),
    "table_scene_mug_stereo_textured.pcd": (307200, 209280, True),
    "mosd_test36.pcd": (307200, 173864, True),
    "mosd_test45.pcd": (307200, 173769, True),
    "mosd_test50.pcd": (307200, 184757, True),
}


@needs_data
@pytest.mark.parametrize("name", sorted(FILES))
def test_every_shared_file_loads(name: str) -> None:
    n, finite, organized = FILES[name]
    c = P.read_pcd(DATA / name)
    assert len(c) == n and c.points.dtype == np.float32 and c.points.shape == (n, 3)
    assert int(c.finite_mask.sum()) == finite
    assert c.is_organized == organized
    if organized:
        assert (c.width, c.height) == (640, 480)
        assert c.colors is not None and c.colors.shape == (n, 3)
    if name.startswith("mosd"):
        objects = {int(v) for v in np.unique(c.labels // 10) if v >= 2}
        assert len(objects) == {"mosd_test36.pcd": 3, "mosd_test45.pcd": 7, "mosd_test50.pcd": 7}[name]


@needs_data
@pytest.mark.parametrize("data", ["ascii", "binary", "binary_compressed"])
def test_pcd_roundtrip_keeps_everything(tmp_path: Path, data: str) -> None:
    c = P.read_pcd(DATA / "mosd_test45.pcd")
    c.normals = np.nan_to_num(c.points * 0.5)
    c.curvature = np.linspace(0, 1, len(c), dtype=np.float32)
    out = tmp_path / f"x_{data}.pcd"
    P.write_pcd(out, c, data=data)
    back = P.read_pcd(out)
    np.testing.assert_array_equal(back.points, c.points)  # NaN == NaN for assert_array_equal
    np.testing.assert_array_equal(back.colors, c.colors)
    np.testing.assert_array_equal(back.labels, c.labels)
    np.testing.assert_array_equal(back.normals, c.normals)
    np.testing.assert_array_equal(back.curvature, c.curvature)
    assert (back.width, back.height) == (640, 480)
    assert out.read_bytes().split(b"DATA ")[1].startswith(data.encode())


@needs_data
@pytest.mark.parametrize("data", ["ascii", "binary"])
def test_ply_roundtrip(tmp_path: Path, data: str) -> None:
    c = P.read_pcd(DATA / "milk.pcd")
    c.colors = np.tile(np.array([[10, 200, 30]], np.uint8), (len(c), 1))
    out = tmp_path / "m.ply"
    P.write_ply(out, c, data=data)
    back = P.read_ply(out)
    np.testing.assert_array_equal(back.points, c.points)
    np.testing.assert_array_equal(back.colors, c.colors)


def test_ply_with_faces_and_doubles(tmp_path: Path) -> None:
    text = (
        "ply\nformat ascii 1.0\ncomment tri\nelement vertex 3\nproperty double x\nproperty double y\n"
        "property double z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
        "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 1 255 0 0\n1 0 1 0 255 0\n0 1 1 0 0 255\n3 0 1 2\n"
    )
    p = tmp_path / "t.ply"
    p.write_text(text)
    c = P.read_ply(p)
    np.testing.assert_allclose(c.points, [[0, 0, 1], [1, 0, 1], [0, 1, 1]])
    np.testing.assert_array_equal(c.colors[0], [255, 0, 0])


def _small_pcd(tmp_path: Path, data: str) -> bytes:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(50, 3)).astype(np.float32)
    p = tmp_path / "s.pcd"
    P.write_pcd(p, pts, data=data)
    return p.read_bytes()


@pytest.mark.parametrize("data", ["ascii", "binary", "binary_compressed"])
def test_truncated_file_names_file_and_offset(tmp_path: Path, data: str) -> None:
    raw = _small_pcd(tmp_path, data)
    bad = tmp_path / "cut.pcd"
    bad.write_bytes(raw[: len(raw) - 40])
    with pytest.raises(FileFormatError) as e:
        P.read_pcd(bad)
    msg = str(e.value)
    assert "cut.pcd" in msg
    assert ("byte offset" in msg) or ("data line" in msg)


def test_lying_header_and_unknown_type(tmp_path: Path) -> None:
    raw = _small_pcd(tmp_path, "ascii").decode()
    cases = {
        "size.pcd": (raw.replace("SIZE 4 4 4", "SIZE 4 4"), "SIZE"),
        "type.pcd": (raw.replace("TYPE F F F", "TYPE F Q F"), "unknown type"),
        "points.pcd": (raw.replace("POINTS 50", "POINTS 60"), "POINTS"),
        "width.pcd": (raw.replace("WIDTH 50", "WIDTH 70").replace("POINTS 50", "POINTS 70"), "data has 50 points"),
    }
    for name, (text, needle) in cases.items():
        p = tmp_path / name
        p.write_text(text)
        with pytest.raises(FileFormatError, match=needle) as e:
            P.read_pcd(p)
        assert name in str(e.value)


def test_bad_lzf_data(tmp_path: Path) -> None:
    raw = bytearray(_small_pcd(tmp_path, "binary_compressed"))
    start = raw.index(b"DATA binary_compressed\n") + len("DATA binary_compressed\n") + 8
    raw[start] = 0xFF  # a back-reference before the start of the output
    p = tmp_path / "lzf.pcd"
    p.write_bytes(bytes(raw))
    with pytest.raises(FileFormatError, match="LZF") as e:
        P.read_pcd(p)
    assert "byte offset" in str(e.value)


def test_missing_file_and_bad_ply(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        P.read_pcd(tmp_path / "nope.pcd")
    p = tmp_path / "bad.ply"
    p.write_text("ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty float x\nend_header\n")
    with pytest.raises(FileFormatError, match="bad.ply"):
        P.read_ply(p)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_mutated_files_never_crash(tmp_path: Path, data: st.DataObject) -> None:
    kind = data.draw(st.sampled_from(["ascii", "binary", "binary_compressed"]))
    raw = bytearray(_small_pcd(tmp_path, kind))
    for _ in range(data.draw(st.integers(1, 8))):
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(0, len(raw)))
    p = tmp_path / "fuzz.pcd"
    p.write_bytes(bytes(raw[:cut]))
    try:
        c = P.read_pcd(p)
        assert c.points.shape[1] == 3
    except FileFormatError as e:
        assert "fuzz.pcd" in str(e)


def test_from_depth_backprojects_and_masks_invalid() -> None:
    depth = np.full((4, 6), 1000, dtype=np.uint16)
    depth[0, 0] = 0
    c = P.from_depth(depth, fx=500.0, fy=400.0, cx=2.0, cy=1.5, depth_scale=0.001)
    assert (c.width, c.height, len(c)) == (6, 4, 24) and c.is_organized
    assert np.isnan(c.points[0]).all()
    u, v = 5, 3
    np.testing.assert_allclose(c.points[v * 6 + u], [(u - 2.0) / 500.0, (v - 1.5) / 400.0, 1.0], rtol=1e-6)
    with pytest.raises(InvalidInput):
        P.from_depth(np.zeros(5), 1, 1, 0, 0)
    with pytest.raises(InvalidParameter):
        P.from_depth(depth, fx=0.0, fy=1.0, cx=0, cy=0)


def test_shape_checks() -> None:
    with pytest.raises(InvalidInput, match=r"\(N, 3\)"):
        P.voxel_down_sample(np.zeros((5, 2)), 0.01)
    with pytest.raises(InvalidInput):
        P.PointCloud(np.zeros((6, 3)), width=4, height=2)
