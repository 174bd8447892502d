"""Glove tracker, recordings, hand data and synthetic demonstrations (issue 7).

The accuracy targets are checked on rendered demonstrations with ground truth: the thesis's
'dispensing water' task in the cluttered kitchen scene (look-alike red/blue/yellow objects) with
Kinect-like noise.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from manualbot.errors import FileFormatError, InvalidDemonstration, InvalidInput, InvalidParameter
from manualbot.sim.demonstrator import render_demo
from manualbot.tracking import (
    Demonstration,
    GloveTracker,
    HandTrajectory,
    Intrinsics,
    TrackerConfig,
)
from manualbot.tracking.hand import (
    axis_angle_to_matrix,
    hand_frames,
    matrix_to_quaternion,
    quaternion_to_axis_angle,
    rotation_angle_between,
    smooth,
)
from conftest import DATA, missing_reason

SHARED = DATA


@pytest.fixture(scope="module")
def water_demo() -> Demonstration:
    return render_demo("dispensing-water", seed=0, clutter=True, noise=True)


@pytest.fixture(scope="module")
def water_track(water_demo: Demonstration) -> HandTrajectory:
    return GloveTracker(water_demo.intrinsics, water_demo.T_robot_camera).track(water_demo)


def _errors(traj: HandTrajectory, demo: Demonstration) -> dict[str, np.ndarray]:
    truth = HandTrajectory(demo.t, demo.truth.B, demo.truth.I, demo.truth.T)
    out = {m: np.linalg.norm(getattr(traj, m) - getattr(truth, m), axis=1) for m in "BIT"}
    out["L"] = np.abs(traj.finger_distance - truth.finger_distance)
    out["angle"] = rotation_angle_between(traj.rotation, truth.rotation)
    return out


# ------------------------------------------------------------------ accuracy on rendered demos
def test_tracker_accuracy_in_clutter_with_noise(water_demo: Demonstration, water_track: HandTrajectory) -> None:
    assert water_demo.meta["clutter"] and water_demo.meta["noise"] and len(water_demo.meta["clutter_objects"]) >= 3
    n = len(water_demo)
    lost = int((~water_track.valid).sum())
    assert lost <= 0.01 * n, f"{lost} of {n} frames lost"
    err = _errors(water_track, water_demo)
    for m in "BIT":
        assert np.nanmedian(err[m]) <= 2e-3, f"marker {m}: median error {np.nanmedian(err[m]) * 1e3:.2f} mm"
    assert np.nanmedian(err["L"]) <= 2e-3
    assert math.degrees(np.nanmedian(err["angle"])) <= 3.0


def test_depth_foreground_rejects_look_alikes(water_demo: Demonstration) -> None:
    """Colour alone (no depth foreground, no geometric check) locks onto the clutter."""
    demo = water_demo
    idx = np.arange(0, len(demo), 15)
    loose = TrackerConfig(bi_range=(0.0, 10.0), bt_range=(0.0, 10.0), it_range=(0.0, 10.0), gate=10.0)
    colour_only = GloveTracker(demo.intrinsics, demo.T_robot_camera, config=loose)
    full = GloveTracker(demo.intrinsics, demo.T_robot_camera)
    bg = full.background_model(demo.depth)
    worst_colour, worst_full, found = 0.0, 0.0, 0
    for k in idx:  # single frames, whole-image search, no prior
        a = colour_only.track_frame(demo.rgb[k], demo.depth[k])
        b = full.track_frame(demo.rgb[k], demo.depth[k], background=bg)
        if a.found:
            worst_colour = max(worst_colour, max(np.linalg.norm(getattr(a, m) - getattr(demo.truth, m)[k]) for m in "BIT"))
        if b.found:  # (the thumb hides under the spout for a frame or two)
            found += 1
            worst_full = max(worst_full, max(np.linalg.norm(getattr(b, m) - getattr(demo.truth, m)[k]) for m in "BIT"))
    assert worst_colour > 0.1  # the look-alike objects win somewhere
    assert found >= 0.9 * len(idx) and worst_full < 0.01


def test_microwave_demo_tracks() -> None:
    demo = render_demo("open-microwave-door", seed=1, clutter=True, noise=True)
    traj = GloveTracker(demo.intrinsics, demo.T_robot_camera).track(demo)
    assert (~traj.valid).sum() <= 0.01 * len(demo)
    err = _errors(traj, demo)
    for m in "BIT":
        assert np.nanmedian(err[m]) <= 2e-3
    labels = [s["label"] for s in demo.truth.segments]
    assert labels == ["reach", "grasp", "transport", "release", "withdraw"]


def test_calibration_learns_marker_colours(water_demo: Demonstration) -> None:
    demo = water_demo
    k = 100
    cam = np.linalg.inv(demo.T_robot_camera)
    regions = {}
    for m in "BIT":
        p = cam[:3, :3] @ getattr(demo.truth, m)[k] + cam[:3, 3]
        u, v = demo.intrinsics.project(p[None])[0]
        r = int(0.6 * demo.intrinsics.fx * 0.012 / p[2])
        regions[m] = (int(u) - r, int(v) - r, 2 * r + 1, 2 * r + 1)
    tracker = GloveTracker(demo.intrinsics, demo.T_robot_camera)
    learned = tracker.calibrate(demo.rgb[k], regions)
    assert len(learned["T"].bands) == 2  # red straddles the hue wrap
    sub = Demonstration(demo.rgb[40:160], demo.depth[40:160], demo.t[40:160], demo.intrinsics, demo.T_robot_camera)
    traj = tracker.track(sub)
    for m in "BIT":
        e = np.linalg.norm(getattr(traj, m) - getattr(demo.truth, m)[40:160], axis=1)
        assert np.nanmedian(e) <= 2e-3
    assert traj.valid.mean() >= 0.97
    with pytest.raises(InvalidInput):
        tracker.calibrate(demo.rgb[k], {"X": (0, 0, 5, 5)})
    with pytest.raises(InvalidInput):
        tracker.calibrate(demo.rgb[k], {"B": (0, 0, 1, 1)})


# ------------------------------------------------------------------ a frame drawn by hand
def _drawn_frame(centres_cam: np.ndarray, intr: Intrinsics, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Spheres at camera-frame centres over a table 1.2 m away, depth ray-traced analytically."""
    h, w = intr.height, intr.width
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u, float)], -1)
    rn = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    depth = np.full((h, w), 1.2)
    rgb = np.full((h, w, 3), (150, 120, 90), np.uint8)
    colours = {"B": (240, 215, 30), "I": (25, 50, 215), "T": (215, 25, 25)}
    for name, c in zip("BIT", centres_cam, strict=True):
        b = rn @ c
        disc = b * b - (c @ c - radius**2)
        hit = disc > 0
        s = b - np.sqrt(np.where(hit, disc, 0))
        z = s * rn[..., 2]
        closer = hit & (z < depth)
        depth[closer] = z[closer]
        rgb[closer] = colours[name]
    return rgb, np.round(depth * 1000).astype(np.uint16)


def test_sphere_centre_from_a_drawn_frame() -> None:
    intr = Intrinsics.kinect()
    centres = np.array([[0.05, 0.02, 1.0], [0.10, -0.03, 0.98], [0.11, 0.07, 1.01]])
    rgb, depth = _drawn_frame(centres, intr, 0.012)
    tracker = GloveTracker(intr)
    mk = tracker.track_frame(rgb, depth)
    assert mk.found
    for name, c in zip("BIT", centres, strict=True):
        assert np.linalg.norm(getattr(mk, name) - c) < 1e-3
    # flat patches: no offset
    flat = GloveTracker(intr, config=TrackerConfig(marker_radius=0.0)).track_frame(rgb, depth)
    assert flat.found and np.linalg.norm(flat.B - centres[0]) > 5e-3
    # camera -> robot transform is applied
    T = np.eye(4)
    T[:3, :3] = axis_angle_to_matrix(np.array([[1.0, 0, 0]]), np.array([math.pi]))[0]
    T[:3, 3] = (0.3, 0.0, 1.2)
    moved = GloveTracker(intr, T).track_frame(rgb, depth)
    assert np.allclose(moved.B, T[:3, :3] @ mk.B + T[:3, 3])


def test_geometric_check_rejects_implausible_triples() -> None:
    intr = Intrinsics.kinect()
    centres = np.array([[0.05, 0.02, 1.0], [0.45, -0.03, 0.98], [0.11, 0.07, 1.01]])  # I 40 cm away
    rgb, depth = _drawn_frame(centres, intr, 0.012)
    assert not GloveTracker(intr).track_frame(rgb, depth).found


# ------------------------------------------------------------------ bad input
def test_bad_frames_raise_or_report(water_demo: Demonstration) -> None:
    demo = water_demo
    tracker = GloveTracker(demo.intrinsics, demo.T_robot_camera)
    with pytest.raises(InvalidInput):
        tracker.track_frame(demo.rgb[0], None)  # type: ignore[arg-type]
    with pytest.raises(InvalidInput):
        tracker.track_frame(demo.rgb[0], demo.depth[0].astype(np.float32))
    with pytest.raises(InvalidInput):
        tracker.track_frame(demo.rgb[0][:240], demo.depth[0])
    with pytest.raises(InvalidDemonstration):
        Demonstration(demo.rgb[:5], demo.depth[:4], demo.t[:5], demo.intrinsics)
    with pytest.raises(InvalidDemonstration):
        Demonstration(demo.rgb[:5, :240], demo.depth[:5, :240], demo.t[:5], demo.intrinsics)
    with pytest.raises(InvalidDemonstration):
        Demonstration(demo.rgb[:3], demo.depth[:3], np.array([0.0, 0.1, 0.1]), demo.intrinsics)
    # black frames and missing depth: kept, marked lost, reported as a gap
    # a clip inside the first transport, where the hand moves all the time (a resting hand would
    # be part of the clip's own background model)
    seg = next(s for s in demo.truth.segments if s["label"] == "transport")
    a = seg["start"] + 3
    rgb = demo.rgb[a:a + 30].copy()
    depth = demo.depth[a:a + 30].copy()
    rgb[10:20] = 0
    depth[22:24] = 0
    clip = Demonstration(rgb, depth, demo.t[a:a + 30], demo.intrinsics, demo.T_robot_camera)
    traj = tracker.track(clip)
    assert len(traj) == 30
    assert traj.gaps() == [(10, 19)]
    assert traj.interpolated[22:24].all() and traj.valid[22:24].all()
    assert np.all(np.isnan(traj.B[10:20]))


def test_gap_filling_and_reporting() -> None:
    tracker = GloveTracker(Intrinsics.kinect(), config=TrackerConfig(max_gap=3, smoothing="none"))
    t = np.arange(40) / 30
    raw = np.zeros((40, 3, 3))
    raw[:, :, 0] = t[:, None]
    raw[:, 1, 1], raw[:, 2, 1] = 0.05, -0.05
    raw[5:8] = np.nan  # short: interpolated
    raw[20:30] = np.nan  # long: reported
    traj = tracker.finish(t, raw)
    assert traj.gaps() == [(20, 29)]
    assert traj.interpolated[5:8].all() and np.allclose(traj.B[5:8, 0], t[5:8])


# ------------------------------------------------------------------ recording formats
def test_recording_roundtrip_folder_and_npz(water_demo: Demonstration, tmp_path: Path) -> None:
    d = water_demo
    from manualbot.tracking.recording import GroundTruth

    clip = Demonstration(d.rgb[:4], d.depth[:4], d.t[:4], d.intrinsics, d.T_robot_camera,
                         GroundTruth(d.truth.B[:4], d.truth.I[:4], d.truth.T[:4], d.truth.segments[:1]),
                         {"task": "clip"})
    for target in (tmp_path / "demo", tmp_path / "demo.npz"):
        clip.save(target)
        back = Demonstration.load(target)
        assert np.array_equal(back.rgb, clip.rgb) and np.array_equal(back.depth, clip.depth)
        assert np.allclose(back.t, clip.t) and back.intrinsics == clip.intrinsics
        assert np.allclose(back.T_robot_camera, clip.T_robot_camera)
        assert np.allclose(back.truth.B, clip.truth.B) and back.truth.segments == clip.truth.segments
        assert back.meta == {"task": "clip"}
    # folder conventions: 8-bit RGB PNG and 16-bit millimetre depth PNG
    depth_png = cv2.imread(str(tmp_path / "demo" / "depth" / "000002.png"), cv2.IMREAD_UNCHANGED)
    assert depth_png.dtype == np.uint16 and np.array_equal(depth_png, clip.depth[2])
    # a missing depth frame is a clear error
    (tmp_path / "demo" / "depth" / "000003.png").unlink()
    with pytest.raises(InvalidDemonstration, match="depth frame 3"):
        Demonstration.load(tmp_path / "demo")
    with pytest.raises(FileFormatError):
        Demonstration.load(tmp_path)  # no demo.json
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(FileFormatError):
        Demonstration.load(tmp_path / "junk.npz")
    with pytest.raises(FileNotFoundError):
        Demonstration.load(tmp_path / "nothing")


# ------------------------------------------------------------------ hand data
def test_hand_frame_definition() -> None:
    B = np.array([[0.0, 0.0, 0.0]])
    I = np.array([[0.06, 0.03, 0.0]])  # noqa: E741
    T = np.array([[0.06, -0.03, 0.0]])
    R = hand_frames(B, I, T)[0]
    assert np.allclose(R[:, 2], [1, 0, 0])  # z along B -> M
    assert np.allclose(R[:, 1], [0, 1, 0])  # y in the B, I, T plane, towards I
    assert np.allclose(R[:, 0], [0, 0, -1])  # x = y x z completes a right-handed frame
    traj = HandTrajectory(np.array([0.0]), B, I, T)
    assert np.isclose(traj.finger_distance[0], 0.06)
    axis, angle = traj.axis_angle
    assert np.allclose(axis_angle_to_matrix(axis, angle)[0], R, atol=1e-9)


def test_quaternion_and_axis_angle_roundtrip() -> None:
    rng = np.random.default_rng(3)
    axes = rng.normal(size=(500, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = rng.uniform(0, math.pi, 500)
    angles[:3] = (0.0, math.pi, math.pi - 1e-9)
    R = axis_angle_to_matrix(axes, angles)
    q = matrix_to_quaternion(R)
    assert np.allclose(np.linalg.norm(q, axis=1), 1) and np.all(q[:, 0] >= 0)
    a2, th2 = quaternion_to_axis_angle(q)
    assert np.allclose(axis_angle_to_matrix(a2, th2), R, atol=1e-7)
    assert np.allclose(th2, angles, atol=1e-6)


def test_csv_roundtrip_and_thesis_columns(water_track: HandTrajectory, tmp_path: Path) -> None:
    path = water_track.to_csv(tmp_path / "hand.csv")
    header = path.read_text().splitlines()[1].split(",")
    assert header[1:9] == ["Pos_x", "Pos_y", "Pos_z", "Orient_x", "Orient_y", "Orient_z", "Orient_angle", "Dist_L"]
    back = HandTrajectory.from_csv(path)
    assert np.allclose(back.B, water_track.B, atol=1e-6, equal_nan=True)
    assert np.array_equal(back.valid, water_track.valid)
    assert np.allclose(back.finger_distance, water_track.finger_distance, atol=1e-6)
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
    with pytest.raises(FileFormatError):
        HandTrajectory.from_csv(tmp_path / "bad.csv")


def test_reads_the_thesis_8d_csv() -> None:
    path = SHARED / "demos" / "demo_8d.csv"
    if not path.exists():
        pytest.skip(missing_reason(SHARED))
    traj = HandTrajectory.from_csv(path)
    assert len(traj) == 1000
    assert np.allclose(traj.position[0], [0.4, -0.2, 0.15])
    assert np.isclose(traj.finger_distance[0], 0.08) and np.isclose(traj.finger_distance[-1], 0.02, atol=1e-4)
    axis, angle = traj.axis_angle
    assert np.allclose(axis[-1], [0.3, 0.4, 0.866], atol=1e-3) and np.isclose(angle[-1], 1.1, atol=1e-6)


def test_smoothing_options() -> None:
    t = np.linspace(0, 1, 101)
    x = np.column_stack([t**2, np.sin(t)])
    noisy = x + np.random.default_rng(0).normal(0, 1e-3, x.shape)
    for method in ("moving-average", "savgol"):
        y = smooth(noisy, 7, method)
        assert np.abs(y - x)[5:-5].std() < np.abs(noisy - x).std()
    with pytest.raises(InvalidInput):
        smooth(x, 4, "moving-average")
    with pytest.raises(InvalidInput):
        smooth(x, 5, "kalman")
    with pytest.raises(InvalidParameter):
        TrackerConfig(smoothing="kalman")


# ------------------------------------------------------------------ end to end: frames -> sub-actions
def test_tracked_demo_segments_into_the_plans_sub_actions(water_demo: Demonstration, water_track: HandTrajectory) -> None:
    from manualbot.segmentation import segment_task

    result = segment_task(water_track)
    truth = water_demo.truth.segments
    assert [s.label for s in result.segments] == [p["label"] for p in truth]
    for s, p in zip(result.segments, truth, strict=True):
        assert abs(s.start - p["start"]) <= 3 and abs(s.end - p["end"]) <= 3, (s, p)
    # the thesis's plan: pick up the cup, place it under the spout, press the key, pick it up again
    assert [a.label for a in result.sub_actions] == ["pick", "place", "press", "pick"]
    assert [a["label"] for a in water_demo.truth.sub_actions] == ["pick", "place", "press", "pick"]


# ------------------------------------------------------------------ command line
def test_cli_track_segment_synth(water_demo: Demonstration, water_track: HandTrajectory, tmp_path: Path,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from manualbot.cli import main

    d = water_demo
    Demonstration(d.rgb[:60], d.depth[:60], d.t[:60], d.intrinsics, d.T_robot_camera).save(tmp_path / "clip")
    assert main(["track", str(tmp_path / "clip"), "-o", str(tmp_path / "hand.csv"), "--plot"]) == 0
    assert len(HandTrajectory.from_csv(tmp_path / "hand.csv")) == 60
    assert (tmp_path / "hand_3d.png").stat().st_size > 10_000
    capsys.readouterr()
    water_track.to_csv(tmp_path / "full.csv")
    assert main(["segment", str(tmp_path / "full.csv"), "--json", "--save-library", str(tmp_path / "lib.json"),
                 "--plot", str(tmp_path / "seg.png")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [a["label"] for a in out["sub_actions"]] == ["pick", "place", "press", "pick"]
    assert (tmp_path / "lib.json").exists() and (tmp_path / "seg.png").exists()
    assert main(["synth-demo", "dispensing-water", "-o", str(tmp_path / "s.npz"), "--frames", "3", "--no-clutter"]) == 0
    small = Demonstration.load(tmp_path / "s.npz")
    assert len(small) == 3 and not small.meta["clutter"]
    assert main(["track", str(tmp_path / "missing"), "-o", str(tmp_path / "x.csv")]) == 1
    assert "no demonstration" in capsys.readouterr().err
