"""A video of a run from the scene's overview camera (world side: a spectator's view, not the robot's).

:class:`RunRecorder` is a :class:`~manualbot.sim.backend.SimBackend` step callback: every
``1 / fps`` seconds of simulated time it renders the ``overview`` camera and writes the frame to an
MP4 file (OpenCV's writer, MPEG-4 part 2), which appears under its final name only when the
recorder is closed without error.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import numpy as np

from manualbot.errors import InvalidParameter, ModelNotFound
from manualbot.sim.backend import SimBackend
from manualbot.sim.runtime import SimWorld

MAX_VIDEO_SIDE = 1920


class RunRecorder:
    """Writes the run as ``path`` (MP4), ``fps`` frames per simulated second, ``width`` x ``height``."""

    def __init__(self, sim: SimWorld, path: str | os.PathLike[str], fps: float = 6.0, width: int = 320, height: int = 240,
                 camera: str = "overview") -> None:
        import cv2

        if not (1.0 <= fps <= 60.0):
            raise InvalidParameter(f"fps must be in [1, 60], got {fps}")
        if not (16 <= width <= MAX_VIDEO_SIDE and 16 <= height <= MAX_VIDEO_SIDE):
            raise InvalidParameter(f"video size must be 16..{MAX_VIDEO_SIDE} px a side, got {width}x{height}")
        self.sim, self.camera, self.size = sim, camera, (int(width), int(height))
        self.path = Path(path)
        self.period = 1.0 / fps
        self.next_t = sim.time
        self.frames = 0
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp.mp4", dir=self.path.parent)
        os.close(fd)
        self._tmp = Path(tmp)
        os.chmod(self._tmp, 0o644)
        self._writer = cv2.VideoWriter(str(self._tmp), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), self.size)
        if not self._writer.isOpened():
            self._tmp.unlink(missing_ok=True)
            raise ModelNotFound("OpenCV cannot write MP4 here (its FFMPEG back end is missing)")

    def __call__(self, _backend: SimBackend | None = None) -> None:
        """Record a frame when the next one is due (a SimBackend ``on_step`` callback)."""
        if self.sim.time + 1e-9 < self.next_t:
            return
        rgb, _ = self.sim.render(self.camera, depth=False, width=self.size[0], height=self.size[1])
        self._writer.write(np.ascontiguousarray(rgb[:, :, ::-1]))
        self.frames += 1
        self.next_t += self.period

    def close(self, keep: bool = True) -> Path | None:
        """Finish the file: renamed to ``path`` when ``keep`` and frames were written, else removed."""
        self._writer.release()
        if keep and self.frames:
            os.replace(self._tmp, self.path)
            return self.path
        with contextlib.suppress(OSError):
            self._tmp.unlink()
        return None


__all__ = ["RunRecorder"]
