"""Headless OpenGL for MuJoCo's offscreen renderer, chosen before ``mujoco`` is imported.

Both sides render: the world its camera frames, the robot its appliance models (the CAD it is
given). When ``MUJOCO_GL`` is not already set this picks EGL (Debian ``libegl1`` +
``libgl1-mesa-dri``, software llvmpipe) if its library loads, else OSMesa (``libosmesa6``). Set
``MUJOCO_GL`` yourself to override (``egl``, ``osmesa`` or ``glfw``).
"""

from __future__ import annotations

import ctypes.util
import os


def pick_gl_backend() -> None:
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


pick_gl_backend()
