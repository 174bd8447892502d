"""Recorded demonstrations in: the documented folder format, video + depth PNGs, ROS 1 / ROS 2
bags written with rosbags' own writer, and loaders that hold against hostile files (issues 16, 17)."""

from __future__ import annotations

import json
import os
import tracemalloc
import zipfile
from pathlib import Path

import cv2
import numpy as np
import pytest

from manualbot.errors import FileFormatError, InvalidDemonstration, InvalidInput, ManualbotError
from manualbot.sim.demonstrator import render_demo
from manualbot.tracking import Demonstration, GloveTracker, HandTrajectory
from manualbot.tracking.formats import load_recording
from manualbot.tracking.rosbag import IMAGE, load_bag, write_bag

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402


@pytest.fixture(scope="module")
def clip() -> Demonstration:
    """40 rendered frames: the hand reaches for the cup (cluttered scene, Kinect-like noise)."""
    return render_demo("dispensing-water", seed=3, clutter=True, noise=True, max_frames=40)


@pytest.fixture(scope="module")
def folder_track(clip: Demonstration, tmp_path_factory: pytest.TempPathFactory) -> HandTrajectory:
    folder = clip.save(tmp_path_factory.mktemp("folder") / "demo")
    demo = Demonstration.load(folder)
    return GloveTracker(demo.intrinsics, demo.T_robot_camera).track(demo)


def _track(demo: Demonstration) -> HandTrajectory:
    return GloveTracker(demo.intrinsics, demo.T_robot_camera).track(demo)


def _max_mm(a: HandTrajectory, b: HandTrajectory) -> float:
    return 1e3 * max(float(np.nanmax(np.linalg.norm(getattr(a, m) - getattr(b, m), axis=1))) for m in "BIT")


# ------------------------------------------------------------------ ROS bags
@pytest.mark.parametrize("name", ["demo.bag", "demo.db3", "demo.mcap", "bagdir"])
def test_bag_round_trips_to_the_folder_trajectory(clip: Demonstration, folder_track: HandTrajectory,
                                                  tmp_path: Path, name: str) -> None:
    path = write_bag(clip, tmp_path / name)
    demo = load_recording(path)
    assert len(demo) == len(clip) and demo.meta["dropped_frames"] == 0
    assert demo.intrinsics == clip.intrinsics
    np.testing.assert_allclose(demo.t, clip.t - clip.t[0], atol=1e-9)
    np.testing.assert_allclose(demo.T_robot_camera, clip.T_robot_camera, atol=1e-12)
    assert demo.meta["camera_pose"].startswith("/tf_static")
    traj = _track(demo)
    assert traj.valid.all() and folder_track.valid.all()
    assert _max_mm(traj, folder_track) <= 0.1


def _write_custom_bag(path: Path, clip: Demonstration, *, ros1: bool, depth_offset_ns: int,
                      depth_encoding: str, colour_encoding: str, extra_colour: bool, with_info: bool = True) -> None:
    """A bag the way a lab records one: bgr8 colour, float metres depth on its own clock, no tf."""
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    T = store.types
    ser = store.serialize_ros1 if ros1 else store.serialize_cdr
    Time, Header, Image = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"], T[IMAGE]
    Info, Roi = T["sensor_msgs/msg/CameraInfo"], T["sensor_msgs/msg/RegionOfInterest"]
    intr = clip.intrinsics
    w, h = intr.width, intr.height

    def hdr(ns: int) -> object:
        st = Time(sec=ns // 10**9, nanosec=ns % 10**9)
        return Header(seq=0, stamp=st, frame_id="cam") if ros1 else Header(stamp=st, frame_id="cam")

    K = np.array([intr.fx, 0, intr.cx, 0, intr.fy, intr.cy, 0, 0, 1.0])
    arrays = {"D": np.zeros(5), "K": K, "R": np.eye(3).ravel(), "P": np.zeros(12)}
    writer = Writer1(path) if ros1 else Writer2(path, version=9)
    with writer:
        cc = writer.add_connection("/cam/color/image_raw", IMAGE, typestore=store)
        cd = writer.add_connection("/cam/depth/image_rect", IMAGE, typestore=store)
        ce = writer.add_connection("/cam2/color/image_raw", IMAGE, typestore=store) if extra_colour else None
        ci = writer.add_connection("/cam/color/camera_info", "sensor_msgs/msg/CameraInfo", typestore=store) if with_info else None
        t0 = 5 * 10**9
        for k in range(len(clip)):
            ns = t0 + int(round(clip.t[k] * 1e9))
            bgr = cv2.cvtColor(clip.rgb[k], cv2.COLOR_RGB2BGR) if colour_encoding == "bgr8" else clip.rgb[k]
            # a padded row (step > width * 3), as some drivers send
            padded = np.zeros((h, 3 * w + 8), np.uint8)
            padded[:, :3 * w] = bgr.reshape(h, 3 * w)
            img = Image(header=hdr(ns), height=h, width=w, encoding=colour_encoding, is_bigendian=0, step=3 * w + 8,
                        data=padded.ravel())
            writer.write(cc, ns, ser(img, IMAGE))
            if ce is not None:
                writer.write(ce, ns, ser(img, IMAGE))
            if depth_encoding == "32FC1":
                metres = clip.depth[k].astype(np.float32) / 1000.0
                metres[clip.depth[k] == 0] = np.nan
                data, step = metres.view(np.uint8).ravel(), 4 * w
            else:
                data, step = clip.depth[k].astype("<u2").view(np.uint8).ravel(), 2 * w
            dns = ns + depth_offset_ns
            dep = Image(header=hdr(dns), height=h, width=w, encoding=depth_encoding, is_bigendian=0, step=step, data=data)
            writer.write(cd, dns, ser(dep, IMAGE))
            if ci is not None:
                fields = {(key if ros1 else key.lower()): v for key, v in arrays.items()}
                info = Info(header=hdr(ns), height=h, width=w, distortion_model="plumb_bob", binning_x=0, binning_y=0,
                            roi=Roi(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False), **fields)
                writer.write(ci, ns, ser(info, "sensor_msgs/msg/CameraInfo"))


@pytest.mark.parametrize("ros1", [True, False])
def test_lab_style_bag_metres_depth_own_clock_topic_choice(clip: Demonstration, folder_track: HandTrajectory,
                                                           tmp_path: Path, ros1: bool) -> None:
    path = tmp_path / ("lab.bag" if ros1 else "lab")
    _write_custom_bag(path, clip, ros1=ros1, depth_offset_ns=7_000_000, depth_encoding="32FC1",
                      colour_encoding="bgr8", extra_colour=True)
    with pytest.raises(InvalidInput, match="2 colour image topics"):
        load_bag(path)  # two colour topics: the user must say which
    with pytest.raises(InvalidInput, match="not a colour image topic"):
        load_bag(path, color_topic="/cam/depth/image_rect")
    demo = load_bag(path, color_topic="/cam/color/image_raw", T_robot_camera=clip.T_robot_camera)
    assert len(demo) == len(clip) and demo.meta["camera_pose"] == "given"
    assert np.array_equal(demo.rgb, clip.rgb)
    # float metres -> millimetres within the float32 rounding
    assert np.max(np.abs(demo.depth.astype(int) - clip.depth.astype(int))) <= 1
    assert _max_mm(_track(demo), folder_track) <= 1.0
    # depth 7 ms late is paired; with a 5 ms bound every frame is dropped
    with pytest.raises(InvalidDemonstration, match="no colour frame has a depth frame"):
        load_bag(path, color_topic="/cam/color/image_raw", max_sync=0.005)
    # no tf and no pose given: the camera frame, said so
    plain = load_bag(path, color_topic="/cam/color/image_raw")
    assert plain.meta["camera_pose"].startswith("identity") and np.array_equal(plain.T_robot_camera, np.eye(4))


def test_bag_without_camera_info_or_depth_is_a_clear_error(clip: Demonstration, tmp_path: Path) -> None:
    short = Demonstration(clip.rgb[:3], clip.depth[:3], clip.t[:3], clip.intrinsics, clip.T_robot_camera)
    _write_custom_bag(tmp_path / "noinfo.bag", short, ros1=True, depth_offset_ns=0, depth_encoding="16UC1",
                      colour_encoding="rgb8", extra_colour=False, with_info=False)
    with pytest.raises(InvalidInput, match="no CameraInfo topics"):
        load_bag(tmp_path / "noinfo.bag")
    (tmp_path / "junk.bag").write_bytes(b"#ROSBAG V2.0\n" + os.urandom(300))
    with pytest.raises(FileFormatError):
        load_recording(tmp_path / "junk.bag")
    (tmp_path / "junk.mcap").write_bytes(os.urandom(300))
    with pytest.raises(FileFormatError):
        load_recording(tmp_path / "junk.mcap")
    with pytest.raises(InvalidInput, match="exists already"):
        write_bag(short, tmp_path / "noinfo.bag")
    with pytest.raises(InvalidInput, match="bags only"):
        load_recording(short.save(tmp_path / "f"), color_topic="/x")
    # a ROS 2 bag folder without its metadata.yaml: pointed at its storage file
    bagdir = write_bag(short, tmp_path / "r2")
    (bagdir / "metadata.yaml").unlink()
    with pytest.raises(FileFormatError, match="bag.db3"):
        load_recording(bagdir)
    assert len(load_recording(bagdir / "bag.db3")) == 3


# ------------------------------------------------------------------ folder: documented keys, video
def _minimal_header(clip: Demonstration, n: int) -> dict:
    i = clip.intrinsics
    return {"t": [float(x) for x in clip.t[:n]],
            "intrinsics": {"fx": i.fx, "fy": i.fy, "cx": i.cx, "cy": i.cy, "width": i.width, "height": i.height},
            "T_robot_camera": clip.T_robot_camera.tolist()}


def _write_frames(folder: Path, clip: Demonstration, n: int, rgb_name: str = "rgb/%06d.png", depth_name: str = "depth/%06d.png") -> None:
    for k in range(n):
        for name, img in ((rgb_name % k, cv2.cvtColor(clip.rgb[k], cv2.COLOR_RGB2BGR)), (depth_name % k, clip.depth[k])):
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            assert cv2.imwrite(str(folder / name), img)


def test_hand_written_folder_loads_and_one_error_names_every_missing_key(clip: Demonstration, tmp_path: Path) -> None:
    folder = tmp_path / "mine"
    _write_frames(folder, clip, 5, "colour/frame-%d.png", "depth/frame-%d.png")
    head = _minimal_header(clip, 5) | {"rgb": "colour/frame-%d.png", "depth": [f"depth/frame-{k}.png" for k in range(5)]}
    (folder / "demo.json").write_text(json.dumps(head))
    demo = Demonstration.load(folder)
    assert np.array_equal(demo.rgb, clip.rgb[:5]) and np.array_equal(demo.depth, clip.depth[:5])
    # everything missing at once, in one message
    (folder / "demo.json").write_text(json.dumps({"intrinsics": {"fx": 500, "fy": 500, "width": 640}}))
    with pytest.raises(FileFormatError) as err:
        Demonstration.load(folder)
    for key in ("'t'", "'intrinsics.cx'", "'intrinsics.cy'", "'intrinsics.height'"):
        assert key in str(err.value)
    bad = _minimal_header(clip, 5) | {"version": 7, "depth_unit": "m", "n_frames": 9, "T_robot_camera": [[1, 0], [0, 1]]}
    (folder / "demo.json").write_text(json.dumps(bad))
    with pytest.raises(FileFormatError) as err:
        Demonstration.load(folder)
    for word in ("'version' 7", "depth_unit", "'n_frames' is 9", "4x4"):
        assert word in str(err.value)


@pytest.mark.parametrize("name", ["../outside/%06d.png", "/etc/%06d.png", "link/%06d.png"])
def test_folder_files_must_stay_inside(clip: Demonstration, tmp_path: Path, name: str) -> None:
    folder = tmp_path / "demo"
    _write_frames(folder, clip, 2)
    (tmp_path / "outside").mkdir()
    (folder / "link").symlink_to(tmp_path / "outside")
    (folder / "demo.json").write_text(json.dumps(_minimal_header(clip, 2) | {"depth": name}))
    with pytest.raises(FileFormatError, match="outside the demonstration folder"):
        Demonstration.load(folder)


def test_hostile_folder_headers(clip: Demonstration, tmp_path: Path) -> None:
    folder = tmp_path / "demo"
    _write_frames(folder, clip, 2)
    cases = ["[" * 100_000 + "]" * 100_000, "{\"t\": [0, 1], \"intrinsics\": 5}", "\"just a string\"",
             json.dumps(_minimal_header(clip, 2) | {"rgb": "%s%s"}), b"\xff\xfe\x00garbage",
             json.dumps(_minimal_header(clip, 2) | {"t": ["a", "b"]}), json.dumps(_minimal_header(clip, 2) | {"t": [1, 0]})]
    for text in cases:
        (folder / "demo.json").write_bytes(text if isinstance(text, bytes) else text.encode())
        with pytest.raises(FileFormatError):
            Demonstration.load(folder)
    # a frame count and image size that would need terabytes: refused before allocating
    huge = _minimal_header(clip, 2)
    huge["t"] = list(range(100_000))
    huge["intrinsics"] |= {"width": 60000, "height": 60000}
    (folder / "demo.json").write_text(json.dumps(huge))
    with pytest.raises(InvalidInput, match="limit"):
        Demonstration.load(folder)
    # a PNG that declares another size than the intrinsics: refused from its header
    (folder / "demo.json").write_text(json.dumps(_minimal_header(clip, 2)))
    cv2.imwrite(str(folder / "depth" / "000001.png"), np.zeros((4000, 4000), np.uint16))
    with pytest.raises(InvalidDemonstration, match="4000x4000"):
        Demonstration.load(folder)
    (folder / "depth" / "000001.png").write_bytes(b"\x89PNG\r\n\x1a\n" + os.urandom(100))
    with pytest.raises(ManualbotError):
        Demonstration.load(folder)


def test_video_plus_depth_pngs(clip: Demonstration, folder_track: HandTrajectory, tmp_path: Path) -> None:
    folder = tmp_path / "video"
    n = len(clip)
    _write_frames(folder, clip, n)
    fps = 30.0
    vw = cv2.VideoWriter(str(folder / "colour.avi"), cv2.VideoWriter_fourcc(*"MJPG"), fps,
                         (clip.intrinsics.width, clip.intrinsics.height))
    assert vw.isOpened()
    for k in range(n):
        vw.write(cv2.cvtColor(clip.rgb[k], cv2.COLOR_RGB2BGR))
    vw.release()
    head = _minimal_header(clip, n)
    del head["t"]  # the video's frame rate gives the time stamps
    (folder / "demo.json").write_text(json.dumps(head | {"video": "colour.avi"}))
    demo = load_recording(folder)
    np.testing.assert_allclose(demo.t, np.arange(n) / fps)
    assert np.array_equal(demo.depth, clip.depth)
    # JPEG-compressed colour: the glove is found in every frame, within a millimetre or two
    traj = _track(demo)
    assert traj.valid.all()
    assert float(np.median(np.linalg.norm(traj.B - folder_track.B, axis=1))) * 1e3 <= 1.0
    (folder / "demo.json").write_text(json.dumps(_minimal_header(clip, n - 5) | {"video": "colour.avi"}))
    with pytest.raises(InvalidDemonstration, match="more than the 35 frames"):
        Demonstration.load(folder)
    (folder / "demo.json").write_text(json.dumps(_minimal_header(clip, n) | {"video": "colour.avi", "rgb": "x%d.png"}))
    with pytest.raises(FileFormatError, match="not both"):
        Demonstration.load(folder)


# ------------------------------------------------------------------ NPZ: bounded, atomic
def test_npz_reads_only_its_members_and_bounds_them(clip: Demonstration, tmp_path: Path) -> None:
    small = Demonstration(clip.rgb[:2], clip.depth[:2], clip.t[:2], clip.intrinsics, clip.T_robot_camera)
    path = small.save(tmp_path / "d.npz")
    # an extra 400 MB array (a few hundred KB compressed) is never decompressed
    with zipfile.ZipFile(path, "a", compression=zipfile.ZIP_DEFLATED) as z, z.open("junk.npy", "w", force_zip64=True) as fh:
        np.lib.format.write_array_header_1_0(fh, {"descr": "<u1", "fortran_order": False, "shape": (400 * 2**20,)})
        block = bytes(2**20)
        for _ in range(400):
            fh.write(block)
    assert path.stat().st_size < 5 * 2**20
    tracemalloc.start()
    back = Demonstration.load(path)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert np.array_equal(back.rgb, small.rgb)
    assert peak < 50 * 2**20, f"peak {peak / 2**20:.0f} MiB"
    with pytest.raises(InvalidInput, match="limit"):
        Demonstration.load(path, max_bytes=1000)
    # a member whose header lies about its shape, a pickled object array, a truncated file
    arrays = {"rgb": small.rgb, "depth": small.depth[:1], "t": small.t, "T_robot_camera": small.T_robot_camera,
              "header": np.array(json.dumps(small._header()))}
    np.savez(tmp_path / "lie.npz", **arrays)
    with pytest.raises(InvalidDemonstration, match="'depth' has shape"):
        Demonstration.load(tmp_path / "lie.npz")
    np.savez(tmp_path / "obj.npz", **(arrays | {"depth": np.array([None, 1], dtype=object)}))
    with pytest.raises(FileFormatError, match="objects"):
        Demonstration.load(tmp_path / "obj.npz")
    data = path.read_bytes()
    for cut in (len(data) // 2, 100, 10):
        (tmp_path / "cut.npz").write_bytes(data[:cut])
        with pytest.raises(FileFormatError):
            Demonstration.load(tmp_path / "cut.npz")


def test_npz_save_is_atomic(clip: Demonstration, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    small = Demonstration(clip.rgb[:2], clip.depth[:2], clip.t[:2], clip.intrinsics, clip.T_robot_camera)
    path = small.save(tmp_path / "d.npz")
    before = path.read_bytes()

    def disk_full(file: object, **arrays: object) -> None:
        Path(str(file)).write_bytes(b"PK half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savez_compressed", disk_full)
    with pytest.raises(OSError):
        Demonstration(clip.rgb[:3], clip.depth[:3], clip.t[:3], clip.intrinsics).save(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npz"]


# ------------------------------------------------------------------ the whole pipeline from a bag
def test_bag_through_the_whole_pipeline(tmp_path: Path) -> None:
    """A rendered pick (reach, grasp, withdraw) -> ROS 2 mcap bag with PNG-compressed colour ->
    track -> segment -> DMP library: the same as from the folder, and the true segments."""
    from manualbot.segmentation import learn_library, segment_task

    demo = render_demo("dispensing-water", seed=1, clutter=True, noise=True, max_frames=120)
    bag = write_bag(demo, tmp_path / "pick.mcap", color_format="png")
    from_bag = load_recording(bag)
    from_folder = Demonstration.load(demo.save(tmp_path / "pick"))
    tb, tf = _track(from_bag), _track(from_folder)
    assert _max_mm(tb, tf) <= 0.1
    seg = segment_task(tb)
    truth = demo.truth.segments[:3]  # the ones the clip holds whole
    assert [s.label for s in seg.segments] == [p["label"] for p in truth] == ["reach", "grasp", "withdraw"]
    assert [a.label for a in seg.sub_actions] == ["pick"]
    for s, p in zip(seg.segments, truth, strict=True):
        assert abs(s.start - p["start"]) <= 3 and abs(s.end - p["end"]) <= 3
    lib_bag, lib_folder = learn_library(tb, seg), learn_library(tf, segment_task(tf))
    assert lib_bag.labels == lib_folder.labels == ["00-reach", "01-grasp", "02-withdraw"]
    for label in lib_bag.labels:
        np.testing.assert_allclose(lib_bag.get(label).rollout().y, lib_folder.get(label).rollout().y, atol=1e-4)
