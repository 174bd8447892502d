"""The world side: the MuJoCo simulation of a task folder, its robot backend, the demonstrator, the verifier.

Importing this package picks a headless OpenGL back end for MuJoCo's offscreen renderer when
``MUJOCO_GL`` is not already set: EGL (Debian ``libegl1`` + ``libgl1-mesa-dri``, software
llvmpipe) if its library loads, else OSMesa (``libosmesa6``). Set ``MUJOCO_GL`` yourself to
override (``egl``, ``osmesa`` or ``glfw``).

Modules:

- :mod:`manualbot.sim.scene`: ``build_world(task, placements) -> World``, the MJCF world builder
  (table, the task folder's appliances and objects, clutter, Kinect-like camera, LWA3 + gripper).
- :mod:`manualbot.sim.runtime`: ``SimWorld``, a running world (the task's declared behaviour:
  presses, latches, flows; RGB-D rendering).
- :mod:`manualbot.sim.backend`: the robot interface and ``SimBackend`` (frames with sensor noise
  from :mod:`manualbot.sim.sensor`, joints, gripper, commands).
- :mod:`manualbot.sim.demonstrator`: a gloved person performing the task folder's demonstration.
- :mod:`manualbot.sim.verify`: the task folder's success checks on the simulator's state.

Only this package reads the simulator's state; the robot side (:mod:`manualbot.execute`) gets a
backend and camera frames.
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
