"""ROS 1 ``.bag`` and ROS 2 (``.db3`` / ``.mcap`` file or bag folder) recordings <-> Demonstration.

Read with the pure-Python ``rosbags`` library (no ROS install). A bag holds:

* a colour ``sensor_msgs/Image`` topic (``rgb8``, ``bgr8``, ``rgba8``, ``bgra8``) or a
  ``sensor_msgs/CompressedImage`` one (JPEG / PNG);
* a depth ``sensor_msgs/Image`` topic registered to colour (same size; ``16UC1`` / ``mono16``
  in millimetres or ``32FC1`` in metres), e.g. RealSense ``aligned_depth_to_color``;
* the colour camera's ``sensor_msgs/CameraInfo`` (intrinsics from ``K``, image size);
* optionally ``/tf_static`` (``tf2_msgs/TFMessage``): the camera pose is the chain of transforms
  from ``robot_frame`` to the colour images' ``frame_id``.

Topics are found by type and encoding; give them explicitly when a bag has several candidates.
Every colour frame is paired with the depth frame nearest in header time stamp (within
``max_sync``, by default half the colour frame period); colour frames without a partner are
dropped and counted in ``meta["dropped_frames"]``. Time stamps are the colour header stamps,
``t[0] = 0``, with the absolute first stamp in ``meta["t0_unix"]``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike

from manualbot.atomicio import atomic_path
from manualbot.errors import (
    FileFormatError,
    InvalidDemonstration,
    InvalidInput,
    InvalidParameter,
    ManualbotError,
    ModelNotFound,
)
from manualbot.tracking.recording import Demonstration, Intrinsics
from manualbot.tracking.recording_files import MAX_RECORDING_BYTES

try:  # optional at import time: only bag users need it (it is in the `test` extra)
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
except ImportError:  # pragma: no cover - exercised only without rosbags
    AnyReader = None

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF = "tf2_msgs/msg/TFMessage"
COLOUR_ENCODINGS = {"rgb8": (3, cv2.COLOR_RGB2BGR), "bgr8": (3, None), "rgba8": (4, cv2.COLOR_RGBA2BGR),
                    "bgra8": (4, cv2.COLOR_BGRA2BGR)}
DEPTH_ENCODINGS = {"16UC1": 2, "mono16": 2, "32FC1": 4}
BAG_SUFFIXES = (".bag", ".db3", ".mcap")
# tf2_msgs/TFMessage is not in rosbags' ROS 1 type store; its one-line definition
_TF_MSG = "geometry_msgs/TransformStamped[] transforms\n"


@dataclass(frozen=True)
class BagTopics:
    """The topics a demonstration was read from."""

    color: str
    depth: str
    camera_info: str


def is_bag(path: Path) -> bool:
    """True for a ``.bag`` / ``.db3`` / ``.mcap`` file or a ROS 2 bag folder (``metadata.yaml``)."""
    return (path.is_file() and path.suffix in BAG_SUFFIXES) or (path.is_dir() and (path / "metadata.yaml").is_file())


def _require_rosbags() -> None:
    if AnyReader is None:
        raise ModelNotFound("reading or writing ROS bags needs the 'rosbags' package: pip install rosbags")


@contextlib.contextmanager
def _open(path: Path) -> Iterator[Any]:
    _require_rosbags()
    if not path.exists():
        raise FileNotFoundError(f"no bag at {path}")
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            yield reader
    except Exception as err:
        # whatever the bag parser (rosbags and the storage libraries below it) raises on a
        # damaged file is a format error; errors of manualbot's own code pass unchanged
        if isinstance(err, ManualbotError) or not _raised_in_parser(err):
            raise
        raise FileFormatError(f"{path}: not a readable ROS bag ({type(err).__name__}: {err})") from None


def _raised_in_parser(err: BaseException) -> bool:
    """True when ``err`` came from rosbags (or a storage library it called): a rosbags frame is
    deeper in the traceback than any manualbot frame."""
    tb = err.__traceback__
    depth, ours, parser = 0, -1, -1
    while tb is not None:
        package = str(tb.tb_frame.f_globals.get("__name__", "")).split(".")[0]
        if package == "manualbot":
            ours = depth
        elif package == "rosbags":
            parser = depth
        tb = tb.tb_next
        depth += 1
    return parser > ours


def _first(reader: Any, conn: Any) -> Any:
    for c, _, raw in reader.messages(connections=[conn]):
        return reader.deserialize(raw, c.msgtype)
    return None


def _pick(kind: str, given: str | None, candidates: list[str], all_topics: list[str], path: Path) -> str:
    if given is not None:
        if given not in candidates:
            raise InvalidInput(f"{path}: topic {given!r} is not a {kind} topic; {kind} topics: {candidates or 'none'} "
                               f"(all topics: {all_topics})")
        return given
    if len(candidates) != 1:
        what = "no" if not candidates else f"{len(candidates)}"
        raise InvalidInput(f"{path}: {what} {kind} topics {candidates if candidates else ''} - name the one to use "
                           f"(all topics: {all_topics})")
    return candidates[0]


def _stamp(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _decode_colour(msg: Any, msgtype: str, w: int, h: int, where: str) -> np.ndarray:
    """A colour message -> (H, W, 3) RGB uint8."""
    if msgtype == COMPRESSED:
        bgr = cv2.imdecode(np.asarray(msg.data, np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            raise FileFormatError(f"{where}: cannot decode the compressed image (format {msg.format!r})")
    else:
        if msg.encoding not in COLOUR_ENCODINGS:
            raise FileFormatError(f"{where}: colour encoding {msg.encoding!r} unsupported (want {', '.join(COLOUR_ENCODINGS)})")
        ch, code = COLOUR_ENCODINGS[msg.encoding]
        px = _rows(msg, w, h, ch, where).reshape(h, w, ch)
        bgr = px if code is None else cv2.cvtColor(px, code)
    if bgr.shape[:2] != (h, w):
        raise InvalidDemonstration(f"{where}: colour image is {bgr.shape[1]}x{bgr.shape[0]}, CameraInfo says {w}x{h}")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _decode_depth(msg: Any, w: int, h: int, where: str) -> np.ndarray:
    """A depth message -> (H, W) uint16 millimetres (0 = no reading)."""
    if msg.encoding not in DEPTH_ENCODINGS:
        raise FileFormatError(f"{where}: depth encoding {msg.encoding!r} unsupported (want {', '.join(DEPTH_ENCODINGS)})")
    if (msg.width, msg.height) != (w, h):
        raise InvalidDemonstration(f"{where}: depth is {msg.width}x{msg.height}, colour {w}x{h}: depth must be "
                                   "registered to colour (e.g. RealSense aligned_depth_to_color)")
    nbytes = DEPTH_ENCODINGS[msg.encoding]
    raw = _rows(msg, w, h, nbytes, where)
    order = ">" if msg.is_bigendian else "<"
    if nbytes == 2:
        return raw.view(f"{order}u2").reshape(h, w).astype(np.uint16)
    metres = raw.view(f"{order}f4").reshape(h, w).astype(np.float64)
    ok = np.isfinite(metres) & (metres > 0) & (metres < 65.535)
    return np.where(ok, np.round(metres * 1000.0), 0).astype(np.uint16)


def _rows(msg: Any, w: int, h: int, bytes_per_px: int, where: str) -> np.ndarray:
    """The pixel bytes of an Image without its row padding, (H, W * bytes_per_px) uint8."""
    if (msg.width, msg.height) != (w, h):
        raise InvalidDemonstration(f"{where}: image is {msg.width}x{msg.height}, CameraInfo says {w}x{h}")
    step = int(msg.step)
    data = np.asarray(msg.data, np.uint8)
    if step < w * bytes_per_px or data.size < step * h:
        raise FileFormatError(f"{where}: {data.size} data bytes with step {step} cannot hold {w}x{h} pixels")
    return np.ascontiguousarray(data[:step * h].reshape(h, step)[:, :w * bytes_per_px])


def _quat_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    q = np.array([w, x, y, z], float)
    n = np.linalg.norm(q)
    if not np.isfinite(n) or n < 1e-9:
        raise FileFormatError(f"/tf_static holds a zero or non-finite rotation quaternion {q}")
    w, x, y, z = q / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _tf_chain(reader: Any, robot_frame: str, camera_frame: str) -> np.ndarray | None:
    """T_robot_camera composed from /tf_static parent->child transforms, None without a chain."""
    parent: dict[str, tuple[str, np.ndarray]] = {}
    for conn in reader.connections:
        if conn.msgtype != TF or conn.topic != "/tf_static":
            continue
        for c, _, raw in reader.messages(connections=[conn]):
            for tr in reader.deserialize(raw, c.msgtype).transforms:
                T = np.eye(4)
                r, p = tr.transform.rotation, tr.transform.translation
                T[:3, :3] = _quat_matrix(r.x, r.y, r.z, r.w)
                T[:3, 3] = (p.x, p.y, p.z)
                parent[tr.child_frame_id.lstrip("/")] = (tr.header.frame_id.lstrip("/"), T)
    T = np.eye(4)
    frame = camera_frame.lstrip("/")
    for _ in range(len(parent) + 1):
        if frame == robot_frame:
            return T
        if frame not in parent:
            return None
        frame, T_parent = parent[frame]
        T = T_parent @ T
    return None  # a loop


@dataclass(frozen=True)
class _Streams:
    """What a bag holds, before colour and depth are paired."""

    rgb: np.ndarray
    depth: np.ndarray
    color_stamps: np.ndarray  # [ns]
    depth_stamps: np.ndarray
    intrinsics: Intrinsics
    T_robot_camera: np.ndarray
    topics: BagTopics
    camera_pose: str


def _read_streams(reader: Any, path: Path, color_topic: str | None, depth_topic: str | None, info_topic: str | None,
                  T_robot_camera: np.ndarray | None, robot_frame: str, max_bytes: int) -> _Streams:
    """Pick the topics, decode every colour and depth message, find the camera pose."""
    conns = {c.topic: c for c in reader.connections}
    topics = sorted(conns)
    images = [c for c in reader.connections if c.msgtype == IMAGE]
    firsts = {c.topic: _first(reader, c) for c in images}
    colour_cands = sorted([t for t, m in firsts.items() if m is not None and m.encoding in COLOUR_ENCODINGS]
                          + [c.topic for c in reader.connections if c.msgtype == COMPRESSED])
    depth_cands = sorted(t for t, m in firsts.items() if m is not None and m.encoding in DEPTH_ENCODINGS)
    color = _pick("colour image", color_topic, colour_cands, topics, path)
    depth = _pick("depth image", depth_topic, depth_cands, topics, path)
    info_cands = sorted(c.topic for c in reader.connections if c.msgtype == CAMERA_INFO)
    if info_topic is None and len(info_cands) > 1:
        near = [t for t in info_cands if t.rsplit("/", 1)[0] == color.rsplit("/", 1)[0]]
        info_cands = near if len(near) == 1 else info_cands
    info_name = _pick("CameraInfo", info_topic, info_cands, topics, path)
    info = _first(reader, conns[info_name])
    K = np.asarray(info.k if reader.is2 else info.K, float)
    if K.shape != (9,):
        raise FileFormatError(f"{path}: {info_name} has a K of {K.size} values, expected 9")
    intr = Intrinsics(float(K[0]), float(K[4]), float(K[2]), float(K[5]), int(info.width), int(info.height))
    w, h = intr.width, intr.height
    n_c, n_d = int(conns[color].msgcount), int(conns[depth].msgcount)
    need = (3 * n_c + 2 * n_d) * w * h
    if need > max_bytes:
        raise InvalidInput(f"{path}: {n_c} colour and {n_d} depth frames of {w}x{h} need {need / 2**30:.2f} GiB, "
                           f"above the limit of {max_bytes / 2**30:.2f} GiB (pass max_bytes= to allow more)")
    rgb = np.empty((n_c, h, w, 3), np.uint8)
    dep = np.empty((n_d, h, w), np.uint16)
    st_c, st_d = np.empty(n_c, np.int64), np.empty(n_d, np.int64)
    k_c = k_d = 0
    camera_frame = ""
    for c, bag_time, raw in reader.messages(connections=[conns[color], conns[depth]]):
        msg = reader.deserialize(raw, c.msgtype)
        stamp = _stamp(msg) or int(bag_time)  # an unstamped header: the recording time
        if c.topic == color and k_c < n_c:
            rgb[k_c] = _decode_colour(msg, c.msgtype, w, h, f"{path}: {color} message {k_c}")
            st_c[k_c] = stamp
            camera_frame = camera_frame or msg.header.frame_id
            k_c += 1
        elif c.topic == depth and k_d < n_d:
            dep[k_d] = _decode_depth(msg, w, h, f"{path}: {depth} message {k_d}")
            st_d[k_d] = stamp
            k_d += 1
    if k_c == 0 or k_d == 0:
        raise InvalidDemonstration(f"{path}: {k_c} colour and {k_d} depth messages: a demonstration needs both")
    pose_note = "given"
    if T_robot_camera is None:
        T_found = _tf_chain(reader, robot_frame, camera_frame) if camera_frame else None
        pose_note = f"/tf_static {robot_frame} -> {camera_frame}" if T_found is not None else \
            f"identity: no /tf_static chain {robot_frame} -> {camera_frame or '(no frame_id)'}"
        T_robot_camera = np.eye(4) if T_found is None else T_found
    return _Streams(rgb[:k_c], dep[:k_d], st_c[:k_c], st_d[:k_d], intr, T_robot_camera,
                    BagTopics(color, depth, info_name), pose_note)


def _pose(value: Any) -> np.ndarray:
    """A finite 4x4 camera pose, or InvalidInput."""
    try:
        T = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInput("T_robot_camera must be a 4x4 matrix of numbers") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InvalidInput(f"T_robot_camera must be a finite 4x4 matrix, got shape {T.shape}")
    return T


def load_bag(path: str | Path, *, color_topic: str | None = None, depth_topic: str | None = None,
             info_topic: str | None = None, T_robot_camera: ArrayLike | None = None, robot_frame: str = "base_link",
             max_sync: float | None = None, max_bytes: int = MAX_RECORDING_BYTES) -> Demonstration:
    """Read a demonstration from a ROS 1 or ROS 2 bag (see the module docstring).

    ``T_robot_camera`` (4x4) overrides the pose from ``/tf_static``; without either the camera
    frame is the robot frame (``meta["camera_pose"]`` says which was used). ``max_sync`` [s]
    bounds the colour-depth stamp difference; ``max_bytes`` the decoded frames.
    """
    path = Path(path)
    if T_robot_camera is not None:
        T_robot_camera = _pose(T_robot_camera)
    if max_sync is not None and not (np.isfinite(max_sync) and max_sync > 0):
        raise InvalidParameter(f"max_sync must be a positive number of seconds, got {max_sync}")
    with _open(path) as reader:
        try:
            streams = _read_streams(reader, path, color_topic, depth_topic, info_topic, T_robot_camera, robot_frame, max_bytes)
        except (AttributeError, TypeError) as err:
            # the bag's own message definitions lack or retype a sensor_msgs field we read
            raise FileFormatError(f"{path}: a message does not match its sensor_msgs / tf2_msgs definition ({err})") from None
    rgb, dep, st_c, st_d = streams.rgb, streams.depth, streams.color_stamps, streams.depth_stamps
    k_c, k_d = len(st_c), len(st_d)
    order_c, order_d = np.argsort(st_c, kind="stable"), np.argsort(st_d, kind="stable")
    st_c, st_d = st_c[order_c], st_d[order_d]
    period = float(np.median(np.diff(st_c))) * 1e-9 if k_c > 1 else 0.04
    tol_ns = int(round((0.5 * period if max_sync is None else max_sync) * 1e9))
    j = np.clip(np.searchsorted(st_d, st_c), 1, max(k_d - 1, 1)) if k_d > 1 else np.zeros(k_c, int)
    if k_d > 1:
        j = np.where(np.abs(st_d[j - 1] - st_c) <= np.abs(st_d[j] - st_c), j - 1, j)
    keep = (np.abs(st_d[j] - st_c) <= tol_ns) & np.concatenate([[True], np.diff(st_c) > 0])
    if not keep.any():
        raise InvalidDemonstration(f"{path}: no colour frame has a depth frame within {tol_ns * 1e-9:.3f} s")
    t = (st_c[keep] - st_c[keep][0]) * 1e-9
    topics = streams.topics
    meta = {"source": str(path), "topics": {"color": topics.color, "depth": topics.depth, "camera_info": topics.camera_info},
            "t0_unix": float(st_c[keep][0]) * 1e-9, "dropped_frames": int((~keep).sum()), "camera_pose": streams.camera_pose}
    return Demonstration(rgb[order_c][keep], dep[order_d][j[keep]], t, streams.intrinsics,
                         np.asarray(streams.T_robot_camera, float), None, meta)


def write_bag(demo: Demonstration, path: str | Path, *, storage: str | None = None, start_time: float = 1.7e9,
              topics: BagTopics = BagTopics("/camera/color/image_raw", "/camera/aligned_depth_to_color/image_raw",
                                            "/camera/color/camera_info"),
              camera_frame: str = "camera_color_optical_frame", robot_frame: str = "base_link",
              color_format: str = "raw") -> Path:
    """Write ``demo`` as a bag: ``.bag`` -> ROS 1; ``.db3`` / ``.mcap`` or a folder -> ROS 2
    (``storage`` "sqlite3" or "mcap" for a folder; default by suffix, else sqlite3).

    Colour ``rgb8`` Images (``color_format="raw"``) or ``CompressedImage`` ("png": lossless,
    about a third of the size; "jpeg"), depth ``16UC1`` [mm], CameraInfo (plumb-bob, no
    distortion) and the camera pose on ``/tf_static``; header stamps ``start_time + t`` [s].
    The bag appears atomically."""
    _require_rosbags()
    if color_format not in ("raw", "png", "jpeg"):
        raise InvalidParameter(f"color_format must be 'raw', 'png' or 'jpeg', got {color_format!r}")
    path = Path(path)
    if path.exists():
        raise InvalidInput(f"{path} exists already; a bag is never overwritten")
    if path.suffix == ".bag":
        ros1 = True
    elif path.suffix in (".db3", ".mcap", ""):
        ros1 = False
        storage = {".mcap": "mcap", ".db3": "sqlite3"}.get(path.suffix, storage or "sqlite3")
        if storage not in ("sqlite3", "mcap"):
            raise InvalidParameter(f"storage must be 'sqlite3' or 'mcap', got {storage!r}")
    else:
        raise InvalidInput(f"{path}: a bag path ends in .bag (ROS 1), .db3 / .mcap or is a folder (ROS 2)")
    path.parent.mkdir(parents=True, exist_ok=True)
    if ros1:
        with atomic_path(path, suffix=".bag") as tmp:
            tmp.unlink()  # rosbags creates the file itself
            _write(demo, tmp, True, None, start_time, topics, camera_frame, robot_frame, color_format)
        return path
    # ROS 2: a bag folder, built beside the target and renamed into place
    work = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        _write(demo, work / "bag", False, storage, start_time, topics, camera_frame, robot_frame, color_format)
        if path.suffix:  # a single storage file was asked for
            (src,) = [p for p in (work / "bag").iterdir() if p.suffix == path.suffix]
            os.replace(src, path)
        else:
            os.replace(work / "bag", path)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return path


def _write(demo: Demonstration, path: Path, ros1: bool, storage: str | None, start_time: float, topics: BagTopics,
           camera_frame: str, robot_frame: str, color_format: str) -> None:
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if ros1:
        store.register(get_types_from_msg(_TF_MSG, TF))
    T = store.types
    Time, Header, Image, Info = (T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"], T[IMAGE], T[CAMERA_INFO])
    Roi = T["sensor_msgs/msg/RegionOfInterest"]
    ser = store.serialize_ros1 if ros1 else store.serialize_cdr
    intr = demo.intrinsics
    w, h = intr.width, intr.height
    K = [intr.fx, 0.0, intr.cx, 0.0, intr.fy, intr.cy, 0.0, 0.0, 1.0]
    P = [intr.fx, 0.0, intr.cx, 0.0, 0.0, intr.fy, intr.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    R = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]

    def header(ns: int, seq: int) -> Any:
        stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        return Header(seq=seq, stamp=stamp, frame_id=camera_frame) if ros1 else Header(stamp=stamp, frame_id=camera_frame)

    def info(hd: Any) -> Any:
        arr = {"D": np.zeros(5), "K": np.array(K), "R": np.array(R), "P": np.array(P)}
        fields = {k if ros1 else k.lower(): v for k, v in arr.items()}
        return Info(header=hd, height=h, width=w, distortion_model="plumb_bob", binning_x=0, binning_y=0,
                    roi=Roi(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False), **fields)

    if ros1:
        writer: Any = Writer1(path)
    else:
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer2(path, version=9, storage_plugin=plugin)
    t0 = int(round(start_time * 1e9))
    with writer:
        kw: dict[str, Any] = {"typestore": store}
        colour_type = IMAGE if color_format == "raw" else COMPRESSED
        c_rgb = writer.add_connection(topics.color, colour_type, **kw)
        c_dep = writer.add_connection(topics.depth, IMAGE, **kw)
        c_inf = writer.add_connection(topics.camera_info, CAMERA_INFO, **kw)
        c_tf = writer.add_connection("/tf_static", TF, **kw)
        tr = _transform_msg(T, demo.T_robot_camera, header(t0, 0), robot_frame, camera_frame, ros1)
        writer.write(c_tf, t0, ser(T[TF](transforms=[tr]), TF))
        for k in range(len(demo)):
            ns = t0 + int(round((demo.t[k] - demo.t[0]) * 1e9))
            hd = header(ns, k)
            if color_format == "raw":
                rgb = Image(header=hd, height=h, width=w, encoding="rgb8", is_bigendian=0, step=3 * w,
                            data=np.ascontiguousarray(demo.rgb[k]).reshape(-1))
            else:
                ok, enc = cv2.imencode(".png" if color_format == "png" else ".jpg", cv2.cvtColor(demo.rgb[k], cv2.COLOR_RGB2BGR))
                if not ok:
                    raise InvalidInput(f"frame {k} could not be encoded as {color_format}")
                rgb = T[COMPRESSED](header=hd, format=f"rgb8; {color_format} compressed bgr8", data=enc.reshape(-1))
            dep = Image(header=hd, height=h, width=w, encoding="16UC1", is_bigendian=0, step=2 * w,
                        data=np.ascontiguousarray(demo.depth[k].astype("<u2")).view(np.uint8).reshape(-1))
            writer.write(c_rgb, ns, ser(rgb, colour_type))
            writer.write(c_dep, ns, ser(dep, IMAGE))
            writer.write(c_inf, ns, ser(info(hd), CAMERA_INFO))


def _transform_msg(T: Any, M: np.ndarray, hd: Any, parent: str, child: str, ros1: bool) -> Any:
    """geometry_msgs/TransformStamped of the 4x4 pose ``M`` (parent <- child)."""
    Rm = M[:3, :3]
    # rotation matrix -> quaternion (w >= 0); the pose is a proper rotation (checked on load)
    w = 0.5 * np.sqrt(max(1.0 + np.trace(Rm), 0.0))
    if w > 1e-6:
        x, y, z = (Rm[2, 1] - Rm[1, 2]) / (4 * w), (Rm[0, 2] - Rm[2, 0]) / (4 * w), (Rm[1, 0] - Rm[0, 1]) / (4 * w)
    else:  # a half turn: the axis from the largest diagonal entry
        i = int(np.argmax(np.diag(Rm)))
        j, k = (i + 1) % 3, (i + 2) % 3
        q = np.zeros(3)
        q[i] = 0.5 * np.sqrt(max(1.0 + Rm[i, i] - Rm[j, j] - Rm[k, k], 0.0))
        q[j] = (Rm[j, i] + Rm[i, j]) / (4 * q[i])
        q[k] = (Rm[k, i] + Rm[i, k]) / (4 * q[i])
        w = (Rm[k, j] - Rm[j, k]) / (4 * q[i])
        x, y, z = q
    hd_parent = dataclasses.replace(hd, frame_id=parent)
    return T["geometry_msgs/msg/TransformStamped"](
        header=hd_parent, child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(M[0, 3]), y=float(M[1, 3]), z=float(M[2, 3])),
            rotation=T["geometry_msgs/msg/Quaternion"](x=float(x), y=float(y), z=float(z), w=float(w))))


__all__ = ["BAG_SUFFIXES", "BagTopics", "is_bag", "load_bag", "write_bag"]
