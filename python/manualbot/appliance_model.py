"""An appliance's MJCF model (its CAD, as a task folder gives it): merging it into a scene and its
footprint on the table.

Both sides use it: the simulator builds its world from the model; the robot renders the same
model to find the appliance in its depth frames (a real robot is given the CAD it was made
from). Units: metres, radians.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from manualbot.errors import InvalidInput
from manualbot.mjcf import Geom, MjcfModel
from manualbot.task_folder import ApplianceSpec


#: MJCF attributes that refer to another element by name (prefixed along with the names).
_REFERENCES = ("material", "mesh", "texture", "hfield", "joint", "joint1", "joint2", "body1", "body2", "site", "geom1",
               "geom2", "tendon", "tendon1", "tendon2", "body", "target", "class", "childclass", "objname")


def merge_appliance(root: ET.Element, app: ApplianceSpec, pose: tuple[float, float, float]) -> None:
    """Copy an appliance model into the scene at ``pose`` (x, y, yaw on the table), prefixing
    every name (and every reference to one) with ``"<appliance>/"``."""
    model = ET.fromstring(app.model_xml)
    prefix = f"{app.name}/"
    defined = {el.get("name") for el in model.iter() if el.get("name")}
    for el in model.iter():
        if el.get("name"):
            el.set("name", prefix + el.get("name", ""))
        for attr in _REFERENCES:
            v = el.get(attr)
            if v is not None and v in defined:
                el.set(attr, prefix + v)
        if el.get("file") is not None:  # meshes load from the task folder, never elsewhere
            el.set("file", str((app.model_path.parent / el.get("file", "")).resolve()))
    x, y, yaw = pose
    wb = root.find("worldbody")
    if wb is None:
        raise InvalidInput("the scene document has no <worldbody> to merge the appliance into")
    frame = ET.SubElement(wb, "body", {"name": prefix.rstrip("/"), "pos": f"{x:.6g} {y:.6g} 0",
                                       "quat": f"{math.cos(yaw / 2):.6g} 0 0 {math.sin(yaw / 2):.6g}"})
    for body in model.findall("worldbody/body"):
        frame.append(body)
    for section in ("asset", "contact", "equality", "actuator", "sensor", "tendon", "default"):
        src = model.find(section)
        if src is None:
            continue
        dst = root.find(section)
        if dst is None:
            dst = ET.SubElement(root, section)
        for child in list(src):
            dst.append(child)


def appliance_footprint(app: ApplianceSpec) -> tuple[float, float, float, float]:
    """The appliance's footprint on the table in its model frame, (x0, x1, y0, y1) m: the
    bounding rectangle of its drawn geoms with the parts at rest (each geom's own bounding box,
    turned with it)."""
    model = MjcfModel.read(app.model_xml, app.model_path.parent, str(app.model_path))
    corners = []
    for g, T in zip(model.geoms, model.geom_poses(model.body_poses(np.eye(4)))):
        lo, hi = _local_bounds(g)
        box = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        corners.append(box @ T[:3, :3].T + T[:3, 3])
    if not corners:
        return (0.0, 0.0, 0.0, 0.0)
    pts = np.concatenate(corners)
    return (float(pts[:, 0].min()), float(pts[:, 0].max()), float(pts[:, 1].min()), float(pts[:, 1].max()))


def _local_bounds(g: Geom) -> tuple[np.ndarray, np.ndarray]:
    """A geom's bounding box in its own frame (m)."""
    if g.mesh is not None:
        return g.mesh.bounds
    p = g.params
    half = {"box": p, "ellipsoid": p, "sphere": (p[0],) * 3, "cylinder": (p[0], p[0], p[1]) if len(p) > 1 else p,
            "capsule": (p[0], p[0], p[1] + p[0]) if len(p) > 1 else p}[g.kind]
    h = np.asarray(half, float)
    return -h, h


def appliance_radius(app: ApplianceSpec) -> float:
    """Radius of a circle about the model origin that covers the appliance's footprint (m)."""
    x0, x1, y0, y1 = appliance_footprint(app)
    return max(math.hypot(x, y) for x in (x0, x1) for y in (y0, y1))
