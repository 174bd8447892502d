"""One entry point for every recording format manualbot reads.

* a demonstration folder (``demo.json`` + colour PNGs or one video + 16-bit depth PNGs) or a
  ``.npz`` file: :meth:`manualbot.tracking.recording.Demonstration.load`;
* a ROS 1 ``.bag``, a ROS 2 ``.db3`` / ``.mcap`` file or ROS 2 bag folder:
  :func:`manualbot.tracking.rosbag.load_bag`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from manualbot.errors import FileFormatError, InvalidInput
from manualbot.tracking.recording import Demonstration
from manualbot.tracking.recording_files import MAX_RECORDING_BYTES
from manualbot.tracking.rosbag import BAG_SUFFIXES, is_bag, load_bag


def load_recording(path: str | Path, *, color_topic: str | None = None, depth_topic: str | None = None,
                   info_topic: str | None = None, T_robot_camera: ArrayLike | None = None,
                   robot_frame: str = "base_link", max_bytes: int = MAX_RECORDING_BYTES) -> Demonstration:
    """Read any supported recording; the topic and pose options apply to ROS bags only (a
    folder or NPZ carries its own camera pose)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no demonstration at {path}")
    if is_bag(path):
        return load_bag(path, color_topic=color_topic, depth_topic=depth_topic, info_topic=info_topic,
                        T_robot_camera=T_robot_camera, robot_frame=robot_frame, max_bytes=max_bytes)
    given = [name for name, v in (("color_topic", color_topic), ("depth_topic", depth_topic),
                                  ("info_topic", info_topic), ("T_robot_camera", T_robot_camera)) if v is not None]
    if given:
        raise InvalidInput(f"{path} is not a ROS bag: {', '.join(given)} apply to bags only")
    if path.is_dir() and not (path / "demo.json").exists():
        storage = sorted(p.name for p in path.iterdir() if p.suffix in BAG_SUFFIXES)[:3]
        if storage:
            raise FileFormatError(f"{path}: no demo.json and no metadata.yaml; to read the bag give one of its "
                                  f"files ({', '.join(storage)})")
    return Demonstration.load(path, max_bytes=max_bytes)


__all__ = ["load_recording"]
