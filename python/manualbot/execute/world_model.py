"""What the robot believes about the scene, from its camera and the models it was given (robot side).

The robot is given each appliance's model (the task folder's MJCF: the CAD the appliance was
made from) and the loose objects' models. From an RGB-D frame it

1. **finds each appliance** by ICP: the model is rendered from the robot's camera at a
   hypothesis (its nominal placement on the table — where the robot was told to look), the
   rendered surface points are aligned point-to-plane onto the frame's points around it, and the
   planar pose (x, y, yaw) is read off; two rounds, since what the camera sees of the model
   depends on the pose;
2. **reads each hinged part's angle** by rendering the posed model at candidate joint angles and
   keeping the one whose part surface the frame explains best (a coarse sweep, then a fine one);
3. **poses every part** by the model's kinematics at the perceived pose and angles;
4. **finds loose objects** by recognition (:mod:`manualbot.execute.perceive`: VFH, CRH, ICP)
   among the clusters of the object's declared colour.

Nothing here reads the simulator: the inputs are the frame (colour, depth, intrinsics, camera
pose) and the task folder's models.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from manualbot import perception as P
from manualbot.errors import ExecutionError
from manualbot.robot.camera import CameraInfo
from manualbot.appliance_model import appliance_radius
from manualbot.mjcf import MjcfModel
from manualbot.model_render import ModelRenderer
from manualbot.task_folder import ApplianceSpec, PartSpec, TaskSpec

RENDER_SCALE = 0.5  # models are rendered at half the camera's resolution (enough for ICP)
TABLE_BAND = 0.008  # m: points this close to the table plane (z = 0) are the table, not an appliance


@dataclass(frozen=True)
class Frame:
    """One RGB-D frame as a robot gets it: colour (H, W, 3) uint8, depth (H, W) metres (0 = no
    reading) and the camera (intrinsics, ``T_world_camera``)."""

    rgb: np.ndarray
    depth: np.ndarray
    camera: CameraInfo

    def points_world(self, stride: int = 2) -> np.ndarray:
        """(N, 3) world points of valid depth pixels (every ``stride``-th row and column)."""
        return _deproject(self.depth[::stride, ::stride], self.camera, stride)


def _deproject(depth: np.ndarray, cam: CameraInfo, stride: float) -> np.ndarray:
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    z = depth.astype(np.float64)
    ok = z > 0
    x = (u[ok] * stride - cam.cx) / cam.fx * z[ok]
    y = (v[ok] * stride - cam.cy) / cam.fy * z[ok]
    pc = np.column_stack([x, y, z[ok]])
    T = cam.T_world_camera
    return pc @ T[:3, :3].T + T[:3, 3]


class ApplianceModel:
    """An appliance's model, read as data (:class:`manualbot.mjcf.MjcfModel`) and rendered from
    the robot's camera (:class:`manualbot.model_render.ModelRenderer`), to be matched against
    frames (see module doc)."""

    def __init__(self, app: ApplianceSpec, parts: dict[str, PartSpec], camera: CameraInfo) -> None:
        self.spec = app
        self.parts = parts
        self.mjcf = MjcfModel.read(app.model_xml, app.model_path.parent, str(app.model_path))
        self.camera = camera
        self.w, self.h = int(camera.width * RENDER_SCALE), int(camera.height * RENDER_SCALE)
        self._renderer = ModelRenderer(self.mjcf)
        self._geom_body = np.array([g.body for g in self.mjcf.geoms], dtype=np.int64)
        # the bodies a hinged part turns (its joint's body and those below it) move with the part
        self._moving_bodies = {n: self.mjcf.subtree(self.mjcf.joint(p.joint).body) for n, p in parts.items()
                               if p.hinge is not None and p.joint is not None}
        moving = sorted({b for bodies in self._moving_bodies.values() for b in bodies})
        self._geom_moving = np.isin(self._geom_body, moving)

    def close(self) -> None:
        """Nothing to release: the model holds no renderer or device."""

    def _bodies(self, pose: tuple[float, float, float], joints: dict[str, float]) -> np.ndarray:
        """World poses of the model's bodies at planar ``pose`` with hinged parts at ``joints``."""
        x, y, yaw = pose
        T = np.eye(4)
        T[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
        T[:2, 3] = (x, y)
        return self.mjcf.body_poses(T, {self._joint_name(n): v for n, v in joints.items()})

    def _joint_name(self, part: str) -> str:
        joint = self.parts[part].joint
        if joint is None:
            raise ExecutionError(f"part {part!r} of the {self.spec.name} has no joint")
        return joint

    def render_points(self, pose: tuple[float, float, float], joints: dict[str, float], part: str | None = None,
                      fixed_only: bool = False) -> np.ndarray:
        """(N, 3) world points of the model's surface as the camera would see it at ``pose``:
        only the points of hinged ``part``'s moving body (and its children) when given, only
        the points of the body that never moves with ``fixed_only`` (where the moving parts, at
        their angles in ``joints``, do not hide it)."""
        return _deproject(self.render_depth(pose, joints, part, fixed_only), self.camera, 1.0 / RENDER_SCALE)

    def render_depth(self, pose: tuple[float, float, float], joints: dict[str, float], part: str | None = None,
                     fixed_only: bool = False) -> np.ndarray:
        """The model's depth image (metres, 0 = not the model) at :data:`RENDER_SCALE` of the
        camera's resolution; ``part`` / ``fixed_only`` as in :meth:`render_points`."""
        depth, labels = self._renderer.render(self._bodies(pose, joints), self.camera, RENDER_SCALE)
        if part is not None or fixed_only:
            # which geom is in front at each pixel: the moving parts, at the believed angles,
            # occlude the fixed body as they do in the frame
            seen = labels >= 0
            keep = np.zeros_like(seen)
            if part is not None:
                keep[seen] = np.isin(self._geom_body[labels[seen]], self._moving_bodies[part])
            else:
                keep[seen] = ~self._geom_moving[labels[seen]]
            depth[~keep] = 0.0
        return depth

    def site_pose(self, part: str, pose: tuple[float, float, float], joints: dict[str, float], site: str | None = None) -> np.ndarray:
        """4x4 world pose of a part's site (or another ``site`` of the model) at ``pose``."""
        return self.mjcf.site_pose(site or self.parts[part].site, self._bodies(pose, joints))

    def joint_range(self, part: str) -> tuple[float, float]:
        """A hinged part's joint limits (rad); a whole turn when the model gives none."""
        j = self.mjcf.joint(self._joint_name(part))
        return j.range if j.range is not None else (-math.pi, math.pi)


@dataclass
class AppliancePose:
    """A perceived appliance: planar pose (x, y, yaw; m, m, rad), hinged parts' angles (rad),
    and the ICP fitness / RMSE of the final alignment."""

    pose: tuple[float, float, float]
    joints: dict[str, float] = field(default_factory=dict)
    fitness: float = 0.0
    rmse: float = 0.0


class SceneModel:
    """The robot's belief about a task's appliances, updated from frames (see module doc)."""

    def __init__(self, task: TaskSpec, camera: CameraInfo) -> None:
        self.task = task
        self.models = {n: ApplianceModel(a, {pn: p for pn, p in task.parts.items() if p.appliance == n}, camera)
                       for n, a in task.appliances.items()}
        self.appliances: dict[str, AppliancePose] = {
            n: AppliancePose((a.placement.xy[0], a.placement.xy[1], a.placement.yaw)) for n, a in task.appliances.items()}

    def close(self) -> None:
        for m in self.models.values():
            m.close()

    def locate(self, frame: Frame, names: list[str] | None = None) -> dict[str, AppliancePose]:
        """Update the appliances (all, or ``names``) from a frame; returns the updated poses."""
        pts = frame.points_world(stride=2)
        pts = pts[pts[:, 2] > TABLE_BAND]  # above the table top
        for n in names or list(self.models):
            self.appliances[n] = self._locate_one(n, pts, frame)
        return {n: self.appliances[n] for n in (names or list(self.models))}

    def _locate_one(self, name: str, pts: np.ndarray, frame: Frame) -> AppliancePose:
        model = self.models[name]
        belief = self.appliances[name]
        pose, joints = belief.pose, dict(belief.joints)
        radius = appliance_radius(model.spec) + 0.05
        fitness = rmse = 0.0
        # a first look starts from the nominal placement; later looks track the belief closely
        for dist in ((0.05, 0.02) if belief.fitness == 0.0 else (0.02, 0.01)):
            near = pts[np.hypot(pts[:, 0] - pose[0], pts[:, 1] - pose[1]) < radius]
            src = model.render_points(pose, joints, fixed_only=True)  # moving parts would drag the fit
            src = src[src[:, 2] > TABLE_BAND]  # as the frame: the table itself is no evidence
            if len(near) < 50 or len(src) < 50:
                raise ExecutionError(f"the camera does not see the {name} near ({pose[0]:.2f}, {pose[1]:.2f}) m "
                                     f"({len(near)} points there)")
            src = src[:: max(1, len(src) // 3000)]
            r = P.icp(src.astype(np.float32), near.astype(np.float32), dist, max_iterations=40)
            T = np.asarray(r.transform, float)
            o = T @ np.array([pose[0], pose[1], 0.0, 1.0])
            pose = (float(o[0]), float(o[1]), pose[2] + math.atan2(T[1, 0], T[0, 0]))
            fitness, rmse = float(r.fitness), float(r.inlier_rmse)
        if belief.fitness > 0.0 and fitness < 0.9 * belief.fitness:
            # worse than the last look (the hand in front of it, a part moved): appliances stand
            # still, so the earlier pose stays
            pose, fitness, rmse = belief.pose, belief.fitness, belief.rmse
        if fitness < 0.3:
            raise ExecutionError(f"the {name} model does not fit the frame (ICP fitness {fitness:.2f})")
        for part, spec in model.parts.items():
            if spec.hinge is not None and spec.joint is not None:
                joints[part] = self._joint_angle(model, part, pose, joints, frame)
        return AppliancePose(pose, joints, fitness, rmse)

    def _joint_angle(self, model: ApplianceModel, part: str, pose: tuple[float, float, float], joints: dict[str, float],
                     frame: Frame) -> float:
        """The hinge angle whose rendered part surface the frame's depth confirms best: the
        smallest mean depth difference over the part's rendered pixels (truncated at 3 cm, so an
        occluding hand costs every candidate alike), over a coarse sweep of the joint range,
        then a fine one."""
        lo, hi = model.joint_range(part)
        step = int(round(1.0 / RENDER_SCALE))
        observed = frame.depth[::step, ::step].astype(np.float64)[: model.h, : model.w]

        def score(a: float) -> float:
            d = model.render_depth(pose, {**joints, part: a}, part=part)
            on = d > 0
            if int(on.sum()) < 20:
                return -np.inf
            seen = observed[on]
            diff = np.where(seen > 0, np.abs(seen - d[on]), 0.03)  # no reading: as bad as far off
            return -float(np.mean(np.minimum(diff, 0.03)))

        coarse = np.linspace(lo, hi, 23)
        best = float(coarse[int(np.argmax([score(a) for a in coarse]))])
        width = (hi - lo) / 22
        fine = np.clip(np.linspace(best - width, best + width, 11), lo, hi)
        return float(fine[int(np.argmax([score(a) for a in fine]))])

    def part_pose(self, part: str, site: str | None = None) -> np.ndarray:
        """4x4 world pose of a part's site (or another site of its appliance) as believed now."""
        app = self.task.parts[part].appliance
        b = self.appliances[app]
        return self.models[app].site_pose(part, b.pose, b.joints, site)

    def joint(self, part: str) -> float:
        """A hinged part's believed angle (rad)."""
        return self.appliances[self.task.parts[part].appliance].joints.get(part, 0.0)


__all__ = ["Frame", "ApplianceModel", "AppliancePose", "SceneModel"]
