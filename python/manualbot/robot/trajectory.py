"""Joint trajectories: the hand-over format between the executor and any robot backend.

A :class:`JointTrajectory` is time stamps (s), joint angles (rad), velocities (rad/s) and
accelerations (rad/s^2) for named joints, plus an optional gripper command (m per finger,
0 = closed). Velocities and accelerations are the commanded ones when the producer gives them,
else central finite differences of ``q``. It exports to

* CSV: the header names columns and units, ``t_s, <joint>_rad..., <joint>_rad_s...,
  <joint>_rad_s2..., gripper_m`` (older files with positions only still load);
* JSON: ``{"format": "manualbot.joint_trajectory/2", "units", "joint_names", "t", "q", "qd",
  "qdd", "gripper"}``;
* a ROS 2 bag (``rosbags``, ``pip install manualbot[ros]``): one ``trajectory_msgs/msg/JointTrajectory``
  with a point per sample (positions, velocities, accelerations, ``time_from_start``), the form
  ``ros2 bag play`` hands to a ``joint_trajectory_controller``.

and loads back from all three.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from manualbot.atomicio import write_text
from manualbot.errors import FileFormatError, InvalidInput, ModelNotFound

FORMAT = "manualbot.joint_trajectory/2"
UNITS = {"t": "s", "q": "rad", "qd": "rad/s", "qdd": "rad/s^2", "gripper": "m"}
DEFAULT_TOPIC = "/joint_trajectory"
# rosbags serialises with the ROS 2 Humble message definitions (JointTrajectory is the same in
# Humble, Jazzy and later).
TRAJECTORY_MSG = "trajectory_msgs/msg/JointTrajectory"


@dataclass
class JointTrajectory:
    """Joint-space trajectory.

    Attributes:
        t: (N,) strictly increasing time stamps (s), starting at 0.
        q: (N, n) joint angles (rad).
        joint_names: n names.
        gripper: optional (N,) finger opening command (m per finger), NaN = unchanged.
        label: what produced it (skill name), for reports.
        qd: optional (N, n) commanded joint velocities (rad/s); None = finite differences of q.
        qdd: optional (N, n) commanded joint accelerations (rad/s^2); None = differences of qd.
        part_starts: sample indices where a joined part begins (:meth:`concatenate`); finite
            differences never cross them, so a step between two skills is not read as a velocity.
    """

    t: np.ndarray
    q: np.ndarray
    joint_names: tuple[str, ...]
    gripper: np.ndarray | None = None
    label: str = ""
    qd: np.ndarray | None = None
    qdd: np.ndarray | None = None
    part_starts: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        self.q = np.asarray(self.q, dtype=float)
        if self.q.ndim != 2 or self.t.ndim != 1 or self.q.shape[0] != self.t.shape[0]:
            raise InvalidInput(f"t (N,) and q (N, n) must agree, got {self.t.shape} and {self.q.shape}")
        if self.q.shape[1] != len(self.joint_names):
            raise InvalidInput(f"q has {self.q.shape[1]} columns but {len(self.joint_names)} joint names")
        if self.t.size == 0 or not np.all(np.isfinite(self.t)) or not np.all(np.isfinite(self.q)):
            raise InvalidInput("trajectory must be non-empty and finite")
        if np.any(np.diff(self.t) <= 0):
            raise InvalidInput("trajectory time stamps must be strictly increasing")
        if self.gripper is not None:
            self.gripper = np.asarray(self.gripper, dtype=float)
            if self.gripper.shape != self.t.shape:
                raise InvalidInput("gripper must have one value per time stamp")
        self.joint_names = tuple(str(n) for n in self.joint_names)
        self.part_starts = tuple(sorted({int(k) for k in self.part_starts}))
        if any(not 0 < k < len(self.t) for k in self.part_starts):
            raise InvalidInput(f"part_starts must lie in 1..{len(self.t) - 1}, got {self.part_starts}")
        for name in ("qd", "qdd"):
            arr = getattr(self, name)
            if arr is None:
                continue
            arr = np.asarray(arr, dtype=float)
            if arr.shape != self.q.shape or not np.all(np.isfinite(arr)):
                raise InvalidInput(f"{name} must be finite with the shape of q {self.q.shape}, got {arr.shape}")
            setattr(self, name, arr)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def sample(self, t: float | np.ndarray) -> np.ndarray:
        """Joint angles at time(s) ``t`` by linear interpolation (clamped at the ends)."""
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.stack([np.interp(ts, self.t, self.q[:, j]) for j in range(self.q.shape[1])], axis=-1)
        return out[0] if np.ndim(t) == 0 else out

    def velocity(self) -> np.ndarray:
        """(N, n) joint velocities (rad/s): the commanded ``qd``, else finite differences of q
        (second-order central inside, one-sided at the ends, exact for non-uniform steps)."""
        if self.qd is not None:
            return self.qd
        return self._per_part_gradient(self.q)

    def acceleration(self) -> np.ndarray:
        """(N, n) joint accelerations (rad/s^2): the commanded ``qdd``, else differences of
        :meth:`velocity`."""
        if self.qdd is not None:
            return self.qdd
        return self._per_part_gradient(self.velocity())

    def _per_part_gradient(self, x: np.ndarray) -> np.ndarray:
        """d x / d t inside each part (a part of one sample has rate 0)."""
        out = np.zeros_like(x)
        bounds = [0, *self.part_starts, len(self.t)]
        for a, b in zip(bounds[:-1], bounds[1:], strict=True):
            if b - a >= 2:
                out[a:b] = np.gradient(x[a:b], self.t[a:b], axis=0, edge_order=1)
        return out

    @staticmethod
    def concatenate(parts: list[JointTrajectory], label: str = "") -> JointTrajectory:
        """Join trajectories end to end in time (each part re-based after the previous one)."""
        if not parts:
            raise InvalidInput("nothing to concatenate")
        names = parts[0].joint_names
        ts, qs, gs, qds, qdds = [], [], [], [], []
        starts: list[int] = []
        offset, count = 0.0, 0
        commanded = all(p.qd is not None and p.qdd is not None for p in parts)
        for p in parts:
            if p.joint_names != names:
                raise InvalidInput("trajectories have different joints")
            tt = p.t - p.t[0] + offset
            if ts:
                tt = tt + 1e-3
            ts.append(tt)
            qs.append(p.q)
            gs.append(p.gripper if p.gripper is not None else np.full(len(p.t), np.nan))
            if commanded:
                qds.append(p.qd)
                qdds.append(p.qdd)
            starts += ([count] if count else []) + [count + k for k in p.part_starts]
            offset, count = float(tt[-1]), count + len(p.t)
        return JointTrajectory(np.concatenate(ts), np.concatenate(qs), names, np.concatenate(gs), label,
                               np.concatenate(qds) if commanded else None, np.concatenate(qdds) if commanded else None,
                               tuple(starts))

    # ---- files --------------------------------------------------------------------------------
    def csv_header(self) -> list[str]:
        return ["t_s", *[f"{n}_rad" for n in self.joint_names], *[f"{n}_rad_s" for n in self.joint_names],
                *[f"{n}_rad_s2" for n in self.joint_names], "gripper_m"]

    def to_csv(self, path: str | Path) -> Path:
        """Write ``t_s, <joint>_rad..., <joint>_rad_s..., <joint>_rad_s2..., gripper_m`` (a header
        row naming the units; an empty gripper cell = unchanged), atomically."""
        p = Path(path)
        g = self.gripper if self.gripper is not None else np.full(len(self.t), np.nan)
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.csv_header())
        for row in np.column_stack([self.t, self.q, self.velocity(), self.acceleration(), g]):
            w.writerow([f"{v:.9g}" if np.isfinite(v) else "" for v in row])
        write_text(p, buf.getvalue())
        return p

    @classmethod
    def from_csv(cls, path: str | Path, label: str = "") -> JointTrajectory:
        """Read :meth:`to_csv` output (or an older positions-only ``t_s, <joint>_rad..., gripper_m``)."""
        p = Path(path)
        if p.is_dir():
            raise FileFormatError(f"{p}: is a folder, expected a joint-trajectory CSV")
        try:
            with p.open(newline="", encoding="utf-8") as fh:
                rows = list(csv.reader(fh))
        except UnicodeDecodeError as err:
            raise FileFormatError(f"{p}: not a text CSV ({err.reason})") from None
        if not rows or not rows[0] or rows[0][0] != "t_s" or rows[0][-1] != "gripper_m":
            raise FileFormatError(f"{p}: not a manualbot joint-trajectory CSV (header t_s,...,gripper_m)")
        head = rows[0][1:-1]
        names = tuple(h.removesuffix("_rad") for h in head if h.endswith("_rad"))
        n = len(names)
        has_derivatives = len(head) == 3 * n and head[n:] == [f"{x}_rad_s" for x in names] + [f"{x}_rad_s2" for x in names]
        if not n or not (has_derivatives or len(head) == n):
            raise FileFormatError(f"{p}: header columns {rows[0]} are not t_s, <joint>_rad..., [<joint>_rad_s..., "
                                  "<joint>_rad_s2...], gripper_m")
        try:
            data = np.array([[float(v) if v != "" else np.nan for v in r] for r in rows[1:]], dtype=float)
        except ValueError as err:
            raise FileFormatError(f"{p}: non-numeric value: {err}") from err
        if data.ndim != 2 or data.shape[0] == 0 or data.shape[1] != len(head) + 2:
            raise FileFormatError(f"{p}: rows do not match the header's {len(head) + 2} columns")
        q = data[:, 1:1 + n]
        qd, qdd = (data[:, 1 + n:1 + 2 * n], data[:, 1 + 2 * n:1 + 3 * n]) if has_derivatives else (None, None)
        return cls(data[:, 0], q, names, data[:, -1], label, qd, qdd)

    def to_dict(self) -> dict:
        """The JSON form: units stated, ``null`` for an unchanged gripper sample."""
        g = None if self.gripper is None else [None if not np.isfinite(v) else float(v) for v in self.gripper]
        return {"format": FORMAT, "units": UNITS, "label": self.label, "joint_names": list(self.joint_names),
                "t": self.t.tolist(), "q": self.q.tolist(), "qd": self.velocity().tolist(),
                "qdd": self.acceleration().tolist(), "gripper": g}

    def to_json(self, path: str | Path) -> Path:
        """Write :meth:`to_dict` as strict JSON, atomically."""
        p = Path(path)
        write_text(p, json.dumps(self.to_dict(), allow_nan=False))
        return p

    @classmethod
    def from_json(cls, path: str | Path) -> JointTrajectory:
        p = Path(path)
        if p.is_dir():
            raise FileFormatError(f"{p}: is a folder, expected a joint-trajectory JSON")
        try:
            d = json.loads(p.read_text(encoding="utf-8"))
            if not isinstance(d, dict):
                raise TypeError(f"top level is a {type(d).__name__}, not an object")
            g = d.get("gripper")
            grip = None if g is None else np.array([np.nan if v is None else v for v in g], dtype=float)
            qd = None if d.get("qd") is None else np.array(d["qd"], dtype=float)
            qdd = None if d.get("qdd") is None else np.array(d["qdd"], dtype=float)
            return cls(np.array(d["t"], dtype=float), np.array(d["q"], dtype=float), tuple(d["joint_names"]), grip,
                       str(d.get("label", "")), qd, qdd)
        except (KeyError, TypeError, ValueError, RecursionError) as err:
            raise FileFormatError(f"{p}: not a manualbot joint-trajectory JSON: {err}") from err

    # ---- ROS 2 ----------------------------------------------------------------------------------
    def to_ros_bag(self, path: str | Path, topic: str = DEFAULT_TOPIC, stamp_ns: int = 0) -> Path:
        """Write a ROS 2 bag folder (sqlite3 storage) holding one ``trajectory_msgs/msg/JointTrajectory``
        on ``topic``: every sample a point with positions (rad), velocities (rad/s), accelerations
        (rad/s^2) and ``time_from_start``; ``header.stamp`` and the bag time = ``stamp_ns`` (0: a
        controller starts it on receipt). The gripper is not part of the message. The folder must
        not exist yet (as with ``ros2 bag record``); it appears whole or not at all.
        """
        Writer, typestore = _rosbags()
        dest = Path(path)
        if dest.exists():
            raise InvalidInput(f"{dest}: already exists; a ROS 2 bag is a new folder")
        if not dest.parent.is_dir():
            raise FileNotFoundError(f"{dest}: folder {dest.parent} does not exist")
        if not isinstance(stamp_ns, int) or not 0 <= stamp_ns < 2**63:
            raise InvalidInput(f"stamp_ns must be an integer in [0, 2**63), got {stamp_ns!r}")
        msg = self.to_ros_message(typestore, stamp_ns)
        staging = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent))
        try:
            bag = staging / dest.name
            with Writer(bag, version=8) as writer:
                conn = writer.add_connection(topic, TRAJECTORY_MSG, typestore=typestore)
                writer.write(conn, stamp_ns, typestore.serialize_cdr(msg, TRAJECTORY_MSG))
            for f in bag.iterdir():
                with open(f, "rb+") as fh:
                    os.fsync(fh.fileno())
            os.replace(bag, dest)
        finally:
            with contextlib.suppress(OSError):
                shutil.rmtree(staging)
        return dest

    def to_ros_message(self, typestore: object | None = None, stamp_ns: int = 0) -> object:
        """This trajectory as a rosbags ``trajectory_msgs/msg/JointTrajectory`` object."""
        if typestore is None:
            _, typestore = _rosbags()
        types = typestore.types  # type: ignore[attr-defined]
        Point, Duration = types["trajectory_msgs/msg/JointTrajectoryPoint"], types["builtin_interfaces/msg/Duration"]
        Header, Time = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
        qd, qdd = self.velocity(), self.acceleration()
        rel = self.t - self.t[0]
        points = []
        for k in range(len(self.t)):
            ns = int(round(rel[k] * 1e9))
            points.append(Point(positions=self.q[k].copy(), velocities=qd[k].copy(), accelerations=qdd[k].copy(),
                                effort=np.zeros(0), time_from_start=Duration(sec=ns // 10**9, nanosec=ns % 10**9)))
        header = Header(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id="")
        return types[TRAJECTORY_MSG](header=header, joint_names=list(self.joint_names), points=points)

    @classmethod
    def from_ros_bag(cls, path: str | Path, topic: str = DEFAULT_TOPIC, label: str = "") -> JointTrajectory:
        """The first ``JointTrajectory`` on ``topic`` of a ROS 2 bag folder."""
        from rosbags.rosbag2 import Reader

        _, typestore = _rosbags()
        p = Path(path)
        if not p.is_dir():
            raise FileFormatError(f"{p}: not a ROS 2 bag folder")
        try:
            with Reader(p) as reader:
                conns = [c for c in reader.connections if c.topic == topic and c.msgtype == TRAJECTORY_MSG]
                raw = next((m[2] for m in reader.messages(connections=conns)), None) if conns else None
                if raw is None:
                    raise FileFormatError(f"{p}: no {TRAJECTORY_MSG} message on topic {topic!r}")
                msg = typestore.deserialize_cdr(raw, TRAJECTORY_MSG)
        except FileFormatError:
            raise
        except Exception as err:  # noqa: BLE001 - rosbags raises its own errors for broken bags
            raise FileFormatError(f"{p}: unreadable ROS 2 bag: {err}") from err
        t = np.array([pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9 for pt in msg.points])
        q = np.array([pt.positions for pt in msg.points], dtype=float)
        qd = np.array([pt.velocities for pt in msg.points], dtype=float)
        qdd = np.array([pt.accelerations for pt in msg.points], dtype=float)
        n = len(msg.joint_names)
        return cls(t, q, tuple(msg.joint_names), None, label, qd if qd.shape == (len(t), n) else None,
                   qdd if qdd.shape == (len(t), n) else None)


def _rosbags() -> tuple[type, object]:
    try:
        from rosbags.rosbag2 import Writer
        from rosbags.typesys import Stores, get_typestore
    except ImportError as err:
        raise ModelNotFound("writing ROS 2 bags needs rosbags: pip install 'manualbot[ros]'") from err
    return Writer, get_typestore(Stores.ROS2_HUMBLE)


__all__ = ["JointTrajectory"]
