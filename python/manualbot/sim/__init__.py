"""Physics simulation backend (MuJoCo) and its scenes.

Importing this package picks a headless OpenGL back end for MuJoCo's offscreen renderer when
``MUJOCO_GL`` is not already set: EGL (Debian ``libegl1`` + ``libgl1-mesa-dri``, software
llvmpipe) if its library loads, else OSMesa (``libosmesa6``). Set ``MUJOCO_GL`` yourself to
override (``egl``, ``osmesa`` or ``glfw``).

Modules:

- :mod:`manualbot.sim.scene`: ``build_world(...) -> World``, the MJCF world builder (table,
  thermos pot, cup, microwave oven, clutter, Kinect-like RGB-D camera, LWA3 arm + gripper).
- :mod:`manualbot.sim.runtime`: ``SimWorld``, a running world (appliance logic: spring keys,
  lock latch, water flow, microwave latch; RGB-D rendering).
"""

from __future__ import annotations

import ctypes.util
import os


def _pick_gl_backend() -> None:
    if os.environ.get("MUJOCO_GL"):
        return
    for backend, lib in (("egl", "EGL"), ("osmesa", "OSMesa")):
        path = ctypes.util.find_library(lib)
        if path is None:
            continue
        try:
            ctypes.CDLL(path)
        except OSError:
            continue
        os.environ["MUJOCO_GL"] = backend
        if backend == "osmesa":
            os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
        else:
            os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
        return


_pick_gl_backend()
