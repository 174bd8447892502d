"""Rerun recordings (.rrd) of a run and of a point-cloud frame, read back with rerun's own reader.

Needs the ``viz`` extra (rerun-sdk, in the ``test`` extra too); the tests that write recordings
skip with that reason when it is not installed, the missing-extra error is tested either way."""

from __future__ import annotations

import builtins
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow", reason="rerun-sdk is not installed (pip install 'manualbot[viz]'; it brings pyarrow)")

from conftest import require_data

PY = sys.executable
ROOT = Path(__file__).resolve().parents[1]


def _rerun():  # noqa: ANN202 - the rerun module
    return pytest.importorskip("rerun", reason="rerun-sdk is not installed (pip install 'manualbot[viz]')")


def read_rrd(path: Path) -> dict[str, dict[str, list]]:
    """entity path -> column name -> values in time order (rows of every chunk), via rerun's reader."""
    from rerun.chunk import RrdReader

    stores = RrdReader(path).recordings()
    assert len(stores) == 1
    out: dict[str, dict[str, list]] = {}
    for chunk in RrdReader(path).store().stream().to_chunks():
        batch = chunk.to_record_batch()
        entity = batch.schema.metadata[b"rerun:entity_path"].decode()
        cols = out.setdefault(entity, {})
        for name in batch.schema.names:
            col = batch.column(name)
            if pa.types.is_temporal(col.type):  # timelines as integer nanoseconds
                col = col.cast(pa.int64())
            cols.setdefault(name, []).extend(col.to_pylist())
    for cols in out.values():
        timeline = next((t for t in ("sim_time", "demo_time") if t in cols), None)
        if timeline is not None and len({len(v) for v in cols.values()}) == 1:  # chunks may come out of order: sort by time
            order = np.argsort(cols[timeline], kind="stable")
            for name in cols:
                cols[name] = [cols[name][i] for i in order]
    return out


@pytest.fixture(scope="module")
def run_recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object, Path]:
    _rerun()
    from manualbot.sim.trials import run_task

    tmp = tmp_path_factory.mktemp("rerun_run")
    res = run_task("dispensing-water", seed=0, demonstration=False, rerun=tmp / "run.rrd", out=tmp / "report")
    return tmp / "run.rrd", res, tmp / "report"


def test_run_recording_holds_the_run(run_recording: tuple[Path, object, Path]) -> None:
    from manualbot.sim.scene import TCP_OFFSET

    path, res, report = run_recording
    assert res.success, res.failure
    data = read_rrd(path)
    # the robot's camera frame and its cloud (world frame under the camera's pose)
    assert "Pinhole:image_from_camera" in data["/world/camera/image"]
    cloud = np.asarray(data["/world/camera/cloud"]["Points3D:positions"][0])
    assert 100_000 < len(cloud) <= 640 * 480 and np.all(np.isfinite(cloud))
    # the clusters the robot segmented and recognised; one of them is the cup it found
    clusters = [e for e in data if e.startswith("/world/perception/cup/cluster_") and not e.endswith("/box")]
    assert len(clusters) >= 2
    labels = [data[f"{e}/box"]["Boxes3D:labels"][0][0] for e in clusters]
    assert any(lab.startswith("cup ") for lab in labels), labels
    det = [e for e in data if e.startswith("/world/perception/detections/") and e.endswith("_cup")]
    assert len(det) == 1
    # its box centre is where the verifier found the robot believed the cup to be (within 1 cm of the truth)
    centre = np.asarray(data[det[0]]["Transform3D:translation"][0][0])
    assert np.linalg.norm(centre[:2] - np.asarray(res.placements["cup"][:2])) < 0.01
    # one planned TCP path per motion skill, from the skill's start
    plans = [e for e in data if e.startswith("/world/robot/plan/")]
    assert len(plans) == sum(s.cartesian is not None for s in res.skills) >= 5
    # the joint log: every sample of joints_measured.csv, measured and commanded
    logged = np.loadtxt(report / "joints_measured.csv", delimiter=",", skiprows=1)
    q1 = np.asarray(data["/robot/joints/arm_1_joint"]["Scalars:scalars"], float).ravel()
    np.testing.assert_allclose(q1, logged[:, 1], atol=2e-6)
    assert len(data["/robot/joints/arm_7_joint_cmd"]["Scalars:scalars"]) == len(logged)
    # the arm drawn by forward kinematics ends at the flange, TCP_OFFSET behind the measured TCP
    arm = [np.asarray(s[0]) for s in data["/world/robot/arm"]["LineStrips3D:strips"]]
    assert len(arm) == len(logged) and arm[0].shape == (9, 3)
    tcp = np.asarray([p[0] for p in data["/world/robot/tcp/now"]["Points3D:positions"]])
    gap = np.linalg.norm(np.array([a[-1] for a in arm]) - tcp, axis=1)
    np.testing.assert_allclose(gap, TCP_OFFSET, atol=1e-3)


def test_hand_trajectory_over_demo_time(tmp_path: Path) -> None:
    _rerun()
    from manualbot.sim.demonstrator import demo_truth
    from manualbot.tracking import HandTrajectory
    from manualbot.viz_rerun import RerunRecording, log_hand

    t, truth = demo_truth("dispensing-water", seed=0)
    B = truth.B.copy()
    B[10:15] = np.nan  # the hand lost for five frames
    hand = HandTrajectory(t, B, truth.I, truth.T)
    with RerunRecording(tmp_path / "hand.rrd") as rec:
        log_hand(rec, "world/demonstration/hand", hand)
    data = read_rrd(tmp_path / "hand.rrd")
    markers = data["/world/demonstration/hand/markers"]["Points3D:positions"]
    assert len(markers) == len(t) - 5 and all(len(m) == 3 for m in markers)
    L = np.asarray(data["/demonstration/finger_distance"]["Scalars:scalars"], float).ravel()
    ok = np.ones(len(t), bool)
    ok[10:15] = False
    np.testing.assert_allclose(L, np.linalg.norm(truth.I - truth.T, axis=1)[ok], atol=1e-6)


def test_perceive_and_recognize_write_recordings(tmp_path: Path) -> None:
    _rerun()
    mug = require_data("pointclouds", "table_scene_mug_stereo_textured.pcd")
    out = subprocess.run([PY, "-m", "manualbot", "perceive", str(mug), "--up", "0", "-0.83", "-0.56", "--json",
                          "--rerun", str(tmp_path / "mug.rrd")], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    data = read_rrd(tmp_path / "mug.rrd")
    assert len(data["/world/cloud"]["Points3D:positions"][0]) == summary["finite_points"]
    assert len(data["/world/perception/cluster_00"]["Points3D:positions"][0]) == summary["clusters"][0]["points"]
    assert "/world/perception/cluster_01" not in data  # the mug is the only cluster
    plane = np.asarray(data["/world/perception/plane"]["Points3D:positions"][0])
    assert len(plane) > 9044  # every point near the plane, not only its voxels

    # recognize: the posed objects' boxes hold their clusters
    db = tmp_path / "objects.db"
    for args in (["db", "meshes", str(tmp_path / "meshes")], ["db", "build", str(tmp_path / "meshes"), "--views", "20", "-o", str(db)]):
        r = subprocess.run([PY, "-m", "manualbot", "-q", *args], capture_output=True, text=True, cwd=tmp_path, timeout=600)
        assert r.returncode == 0, r.stderr
    milk = require_data("pointclouds", "milk_cartoon_all_small_clorox.pcd")
    r = subprocess.run([PY, "-m", "manualbot", "recognize", str(milk), "--db", str(db), "--min-score", "0.0", "--json",
                        "--rerun", str(tmp_path / "milk.rrd")], capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr
    dets = json.loads(r.stdout)["detections"]
    data = read_rrd(tmp_path / "milk.rrd")
    posed = [e for e in data if e.startswith("/world/perception/detections/") and not e.endswith("/box")]
    assert len(posed) == len([d for d in dets if d["label"] != "unknown"]) >= 1
    for e in posed:
        half = np.asarray(data[f"{e}/box"]["Boxes3D:half_sizes"][0])
        assert np.all(half > 0.005) and np.all(half < 0.5)


def test_cli_run_rerun_flag(tmp_path: Path) -> None:
    _rerun()
    r = subprocess.run([PY, "-m", "manualbot", "run", "dispensing-water", "--no-demonstration", "--rerun", str(tmp_path / "r.rrd")],
                       capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr
    assert f"rerun recording: {tmp_path / 'r.rrd'}" in r.stdout
    assert "/world/robot/arm" in read_rrd(tmp_path / "r.rrd")
    # a folder where the file should go: one line, before the run
    bad = subprocess.run([PY, "-m", "manualbot", "run", "dispensing-water", "--rerun", str(tmp_path)],
                         capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert bad.returncode == 1 and len(bad.stderr.strip().splitlines()) == 1 and "is a folder" in bad.stderr


def test_missing_extra_is_a_clear_error(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from manualbot.errors import ModelNotFound
    from manualbot.sim.trials import run_task
    from manualbot.viz_rerun import RerunRecording

    real_import = builtins.__import__

    def no_rerun(name: str, *args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        if name == "rerun" or name.startswith("rerun."):
            raise ImportError("No module named 'rerun'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_rerun)
    with pytest.raises(ModelNotFound, match=r"manualbot\[viz\]"):
        RerunRecording(tmp_path / "x.rrd")
    with pytest.raises(ModelNotFound, match=r"manualbot\[viz\]"):
        run_task("dispensing-water", demonstration=False, rerun=tmp_path / "x.rrd")  # before any work
    assert not list(tmp_path.iterdir())


def test_failed_recording_leaves_no_file(tmp_path: Path) -> None:
    _rerun()
    from manualbot.errors import InvalidInput
    from manualbot.viz_rerun import RerunRecording, log_cloud

    with pytest.raises(InvalidInput, match="must be"), RerunRecording(tmp_path / "x.rrd") as rec:
        log_cloud(rec, "world/cloud", np.zeros((5, 2)))
    assert not list(tmp_path.iterdir())


def test_track_records_the_demonstration(tmp_path: Path) -> None:
    """`track --rerun`: every colour frame over demo_time, the first frame's cloud, the tracked
    hand next to the rendered demonstration's ground truth."""
    _rerun()
    r = subprocess.run([PY, "-m", "manualbot", "-q", "synth-demo", "dispensing-water", "-o", str(tmp_path / "d.npz"), "--frames", "40"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([PY, "-m", "manualbot", "track", str(tmp_path / "d.npz"), "-o", str(tmp_path / "h.csv"), "--json",
                        "--rerun", str(tmp_path / "d.rrd")], capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    data = read_rrd(tmp_path / "d.rrd")
    assert len(data["/world/camera/image"]["EncodedImage:blob"]) == summary["frames"] == 40
    assert len(data["/world/camera/cloud"]["Points3D:positions"][0]) > 100_000
    hand, truth = data["/world/demonstration/hand/markers"], data["/world/demonstration/truth/markers"]
    assert len(hand["demo_time"]) == 40 - summary["lost"] and len(truth["demo_time"]) == 40
    # at the frames the hand was found, marker B is within a centimetre of the truth
    at = {t: np.asarray(p[0]) for t, p in zip(truth["demo_time"], truth["Points3D:positions"], strict=True)}
    gaps = [np.linalg.norm(np.asarray(p[0]) - at[t]) for t, p in zip(hand["demo_time"], hand["Points3D:positions"], strict=True)]
    assert len(gaps) >= 30 and np.median(gaps) < 0.01
