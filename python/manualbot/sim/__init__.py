"""The world side: the MuJoCo simulation of a task folder, its robot backend, the demonstrator, the verifier.

Importing this package picks a headless OpenGL back end (:mod:`manualbot.gl`).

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

import manualbot.gl  # noqa: F401  (headless GL back end, before mujoco loads)
