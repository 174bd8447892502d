"""A model's solids seen by a pinhole camera: depth and which geom, by exact ray casting in Rust
(``_core.SolidSet``, over ``pointcloud::render``).

The robot renders the appliance model it was given to find the appliance in its depth frames
(:mod:`manualbot.execute.world_model`); ``manualbot model --depth`` shows a task-folder author
what the robot sees of their model. Units: metres; the camera is OpenCV's optical frame.
"""

from __future__ import annotations

import numpy as np

from manualbot import _core
from manualbot.mjcf import MjcfModel
from manualbot.robot.camera import CameraInfo

NEAR, FAR = 0.01, 10.0  # m: the rendered depth range


class ModelRenderer:
    """Renders an :class:`~manualbot.mjcf.MjcfModel` (its solids prepared once)."""

    def __init__(self, model: MjcfModel) -> None:
        self.model = model
        shapes: list[tuple[str, list[float]]] = []
        meshes: list[tuple[np.ndarray, np.ndarray]] = []
        for g in model.geoms:
            if g.mesh is None:
                shapes.append((g.kind, list(g.params)))
            else:
                shapes.append(("mesh", [float(len(meshes))]))
                meshes.append((g.mesh.vertices, g.mesh.faces))
        self._solids = _core.SolidSet(shapes, list(range(len(model.geoms))), meshes)

    def render(self, body_poses: np.ndarray, camera: CameraInfo, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Depth (H, W) float64 metres (0 = no model) and the index of the geom seen (H, W) int32
        (−1 = none) with the bodies at ``body_poses`` (:meth:`MjcfModel.body_poses`), at ``scale``
        of the camera's resolution: exactly the camera's every (1 / ``scale``)-th pixel."""
        w, h = int(camera.width * scale), int(camera.height * scale)
        intrinsics = (w, h, camera.fx * scale, camera.fy * scale, camera.cx * scale, camera.cy * scale, NEAR, FAR)
        poses = np.ascontiguousarray(self.model.geom_poses(body_poses))
        depth, labels = self._solids.render(poses, np.ascontiguousarray(camera.T_world_camera, dtype=np.float64), intrinsics)
        return depth.astype(np.float64), labels


__all__ = ["ModelRenderer"]
