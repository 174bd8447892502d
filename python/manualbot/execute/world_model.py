"""What the robot believes about the scene, from its camera and the models it was given (robot side).

The robot is given each appliance's model (the task folder's MJCF: the CAD the appliance was
made from) and the loose objects' models. From an RGB-D frame it

1. **finds each appliance**: the first look searches the region the robot was told to look in
   (the appliance's nominal placement +- its declared range, :meth:`SceneModel._search`): the
   model's surface points, rendered once, are moved over a grid of planar poses and each pose is
   scored by how well the frame's depth confirms them; the best few are refined by ICP — the model
   rendered from the robot's camera at the hypothesis, its points aligned point-to-plane onto the
   frame's points around it, the planar pose (x, y, yaw) read off, two rounds since what the
   camera sees of the model depends on the pose — and the one the frame confirms best is kept,
   then polished on a fine grid scored the same way (ICP may slide along a face the camera barely
   sees); later looks track the belief by ICP, and keep the believed pose unless the frame's
   depth confirms the moved one better (ICP may turn a round body about its axis);
2. **reads each hinged part's angle** by rendering the posed model at candidate joint angles and
   keeping the one that explains the frame best where the part is or could be (a coarse sweep,
   then a fine one);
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
SEARCH_STEP = (0.02, math.radians(3.0))  # m, rad: the first look's grid (within ICP's 5 cm reach)
SEARCH_MARGIN = (0.02, math.radians(3.0))  # m, rad searched beyond the declared range (and with none)
SEARCH_POINTS = 1500  # model points scored per hypothesis
SEARCH_KEEP = 3  # coarse hypotheses refined by ICP
POLISH = (0.012, 0.003, math.radians(1.5), math.radians(0.5))  # m, m, rad, rad: half-width and step of the final grid
DEPTH_TRUNC = 0.03  # m: a depth difference counts at most this much (an occluder costs alike everywhere)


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

    def body_poses(self, pose: tuple[float, float, float], joints: dict[str, float]) -> np.ndarray:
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
        depth, labels = self._renderer.render(self.body_poses(pose, joints), self.camera, RENDER_SCALE)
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

    def render_depth_and_part(self, pose: tuple[float, float, float], joints: dict[str, float], part: str) -> tuple[np.ndarray, np.ndarray]:
        """The whole model's depth image (as :meth:`render_depth`) and where hinged ``part``'s
        moving bodies are in front in it (bool)."""
        depth, labels = self._renderer.render(self.body_poses(pose, joints), self.camera, RENDER_SCALE)
        seen = labels >= 0
        mask = np.zeros_like(seen)
        mask[seen] = np.isin(self._geom_body[labels[seen]], self._moving_bodies[part])
        return depth, mask

    def site_pose(self, part: str, pose: tuple[float, float, float], joints: dict[str, float], site: str | None = None) -> np.ndarray:
        """4x4 world pose of a part's site (or another ``site`` of the model) at ``pose``."""
        return self.mjcf.site_pose(site or self.parts[part].site, self.body_poses(pose, joints))

    def joint_range(self, part: str) -> tuple[float, float]:
        """A hinged part's joint limits (rad); a whole turn when the model gives none."""
        j = self.mjcf.joint(self._joint_name(part))
        return j.range if j.range is not None else (-math.pi, math.pi)


def _table_depth(cam: CameraInfo, h: int, w: int, step: int) -> np.ndarray:
    """(h, w) depth (m) of the table plane (world z = 0) at the model renders' pixels; 0 where
    a pixel's ray does not meet it."""
    v, u = np.mgrid[0:h, 0:w] * float(step)
    rays = np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones_like(u)], axis=-1)
    dz = rays @ cam.T_world_camera[2, :3]  # world z change per metre of depth
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dz < -1e-9, -cam.T_world_camera[2, 3] / dz, 0.0)
    return t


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
        belief = self.appliances[name]
        if belief.fitness > 0.0:  # later looks track the belief closely
            pose, fitness, rmse = self._icp(name, belief.pose, belief.joints, pts, (0.02, 0.01))
            # ICP may slide a round body about its axis (the hand in front of what breaks the
            # symmetry): a moved pose stands only if the frame's depth confirms it better
            if self._fixed_cost(name, pose, belief.joints, frame) >= self._fixed_cost(name, belief.pose, belief.joints, frame):
                pose, fitness, rmse = belief.pose, max(fitness, belief.fitness), belief.rmse
        else:  # a first look searches the region, refines the best hypotheses, keeps the best confirmed
            tried, errors = [], []
            for start in self._search(name, frame):
                try:
                    p, f, e = self._icp(name, start, belief.joints, pts, (0.05, 0.02))
                except ExecutionError as err:  # a hypothesis whose surroundings the camera does not see
                    errors.append(err)
                    continue
                seen = self.models[name].render_points(p, belief.joints)
                tried.append((float(self._depth_cost(seen[seen[:, 2] > TABLE_BAND], frame)), p, f, e))
            if not tried:
                raise errors[0]
            _, pose, fitness, rmse = min(tried, key=lambda t: t[0])
            # ICP may slide along a face the camera barely sees; the depth of the whole model settles it
            _, x, y, yaw = self._grid(name, pose, belief.joints, False, frame, POLISH)[0]
            pose = (x, y, yaw)
        if belief.fitness > 0.0 and fitness < 0.9 * belief.fitness:
            # worse than the last look (the hand in front of it, a part moved): appliances stand
            # still, so the earlier pose stays
            pose, fitness, rmse = belief.pose, belief.fitness, belief.rmse
        if fitness < 0.3:
            raise ExecutionError(f"the {name} model does not fit the frame (ICP fitness {fitness:.2f})")
        model, joints = self.models[name], dict(belief.joints)
        for part, spec in model.parts.items():
            if spec.hinge is not None and spec.joint is not None:
                joints[part] = self._joint_angle(model, part, pose, joints, frame)
        return AppliancePose(pose, joints, fitness, rmse)

    def _search(self, name: str, frame: Frame) -> list[tuple[float, float, float]]:
        """The first look's hypotheses, best first: the whole model (its parts at their initial
        angles: the evidence is what the camera sees) rendered once at the nominal placement, moved rigidly over a grid of (x, y, yaw) covering the declared range
        (+ :data:`SEARCH_MARGIN`), each pose scored by :meth:`_depth_cost`; the best
        :data:`SEARCH_KEEP`, at least a grid step and a half apart."""
        pl = self.models[name].spec.placement
        (sxy, syaw), (mxy, myaw) = SEARCH_STEP, SEARCH_MARGIN
        scored = self._grid(name, (pl.xy[0], pl.xy[1], pl.yaw), {}, False, frame,
                            (pl.xy_range + mxy, sxy, pl.yaw_range + myaw, syaw))
        kept: list[tuple[float, float, float]] = []
        for _, x, y, yaw in scored:
            if all(math.hypot(x - k[0], y - k[1]) > 1.5 * sxy or abs(yaw - k[2]) > 1.5 * syaw for k in kept):
                kept.append((x, y, yaw))
            if len(kept) == SEARCH_KEEP:
                break
        return kept

    def _grid(self, name: str, pose: tuple[float, float, float], joints: dict[str, float], fixed_only: bool, frame: Frame,
              grid: tuple[float, float, float, float]) -> list[tuple[float, float, float, float]]:
        """(cost, x, y, yaw) of every pose of a grid about ``pose`` (``grid``: xy half-width and
        step, yaw half-width and step), best first: the model rendered once at ``pose`` and moved
        rigidly, scored by :meth:`_depth_cost`."""
        src = self.models[name].render_points(pose, joints, fixed_only=fixed_only)
        src = src[src[:, 2] > TABLE_BAND]
        if len(src) < 50:
            raise ExecutionError(f"the {name} model, rendered at ({pose[0]:.2f}, {pose[1]:.2f}) m, is out of the camera's view")
        src = src[:: max(1, len(src) // SEARCH_POINTS)]
        rel = src[:, :2] - np.asarray(pose[:2])
        wxy, sxy, wyaw, syaw = grid
        dxy = np.arange(-wxy, wxy + 1e-9, sxy)
        offsets = np.array([(dx, dy) for dx in dxy for dy in dxy])
        scored = []
        for dyaw in np.arange(-wyaw, wyaw + 1e-9, syaw):
            c, s = math.cos(dyaw), math.sin(dyaw)
            turned = np.column_stack([rel @ np.array([[c, s], [-s, c]]) + np.asarray(pose[:2]), src[:, 2]])
            costs = self._depth_cost(turned, frame, offsets)
            scored += [(float(k), pose[0] + o[0], pose[1] + o[1], pose[2] + float(dyaw)) for k, o in zip(costs, offsets)]
        return sorted(scored)

    def _fixed_cost(self, name: str, pose: tuple[float, float, float], joints: dict[str, float], frame: Frame) -> float:
        """:meth:`_depth_cost` of the appliance's fixed body rendered at ``pose``."""
        pts = self.models[name].render_points(pose, joints, fixed_only=True)
        return float(self._depth_cost(pts[pts[:, 2] > TABLE_BAND], frame))

    @staticmethod
    def _depth_cost(pts: np.ndarray, frame: Frame, offsets: np.ndarray | None = None) -> np.ndarray:
        """Mean depth difference (m, each truncated at :data:`DEPTH_TRUNC`; no reading or out
        of view counts as :data:`DEPTH_TRUNC`) between the frame and world points ``pts`` (N, 3)
        moved by each horizontal offset (M, 2) (one cost per offset; a scalar without offsets)."""
        cam = frame.camera
        Rt = cam.T_world_camera[:3, :3].T
        pc = (pts - cam.T_world_camera[:3, 3]) @ Rt.T  # (N, 3) in the camera frame
        shift = np.zeros((1, 3)) if offsets is None else np.column_stack([offsets, np.zeros(len(offsets))]) @ Rt.T
        q = pc[None, :, :] + shift[:, None, :]  # (M, N, 3)
        z = q[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.rint(cam.fx * q[..., 0] / z + cam.cx)
            v = np.rint(cam.fy * q[..., 1] / z + cam.cy)
        h, w = frame.depth.shape
        inside = (z > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        seen = np.zeros_like(z)
        seen[inside] = frame.depth[v[inside].astype(int), u[inside].astype(int)]
        diff = np.where(seen > 0, np.minimum(np.abs(seen - z), DEPTH_TRUNC), DEPTH_TRUNC)
        cost = diff.mean(axis=1)
        return cost if offsets is not None else cost[0]

    def _icp(self, name: str, pose: tuple[float, float, float], joints: dict[str, float], pts: np.ndarray,
             dists: tuple[float, ...]) -> tuple[tuple[float, float, float], float, float]:
        """ICP of the model's fixed body from ``pose`` onto the frame's points around it, one round
        per max correspondence distance in ``dists``; returns the pose, fitness and RMSE."""
        model = self.models[name]
        radius = appliance_radius(model.spec) + 0.05
        fitness = rmse = 0.0
        for dist in dists:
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
        return pose, fitness, rmse

    def _joint_angle(self, model: ApplianceModel, part: str, pose: tuple[float, float, float], joints: dict[str, float],
                     frame: Frame) -> float:
        """The hinge angle at which the rendered scene (the whole model with the part at that
        angle, the table behind it) explains the frame's depth best over every pixel the part
        covers at some candidate angle: the smallest mean depth difference there (truncated at
        3 cm, so an occluding hand costs every candidate alike), over a coarse sweep of the joint
        range, then a fine one. Where the part is not, the candidate must explain what is seen
        instead (a lifted lid shows the body under it): scored over the part's own pixels, a lid
        lifted to 63 deg, the appliance believed turned 16 deg, read as shut (boiling-water seed 9;
        this reads it at 64 deg)."""
        lo, hi = model.joint_range(part)
        step = int(round(1.0 / RENDER_SCALE))
        observed = frame.depth[::step, ::step].astype(np.float64)[: model.h, : model.w]
        table = _table_depth(model.camera, model.h, model.w, step)

        def sweep(angles: np.ndarray, union: np.ndarray) -> tuple[float, np.ndarray]:
            renders = [model.render_depth_and_part(pose, {**joints, part: float(a)}, part) for a in angles]
            union = union | np.logical_or.reduce([m for _, m in renders])
            if int(union.sum()) < 20:
                return float(angles[0]), union
            seen = observed[union]
            costs = []
            for d, _ in renders:
                pred = np.where(d[union] > 0, d[union], table[union])
                diff = np.where(seen > 0, np.abs(seen - pred), 0.03)  # no reading: as bad as far off
                costs.append(float(np.mean(np.minimum(diff, 0.03))))
            return float(angles[int(np.argmin(costs))]), union

        best, union = sweep(np.linspace(lo, hi, 23), np.zeros((model.h, model.w), bool))
        width = (hi - lo) / 22
        best, _ = sweep(np.clip(np.linspace(best - width, best + width, 11), lo, hi), union)
        return best

    def part_pose(self, part: str, site: str | None = None) -> np.ndarray:
        """4x4 world pose of a part's site (or another site of its appliance) as believed now."""
        app = self.task.parts[part].appliance
        b = self.appliances[app]
        return self.models[app].site_pose(part, b.pose, b.joints, site)

    def joint(self, part: str) -> float:
        """A hinged part's believed angle (rad)."""
        return self.appliances[self.task.parts[part].appliance].joints.get(part, 0.0)


__all__ = ["Frame", "ApplianceModel", "AppliancePose", "SceneModel"]
