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
    bounding rectangle of its geoms (boxes by their half sizes, round geoms by their radius)."""
    x0 = y0 = math.inf
    x1 = y1 = -math.inf
    for body, off in _bodies_with_offsets(ET.fromstring(app.model_xml).find("worldbody")):
        for g in body.findall("geom"):
            pos = np.fromstring(g.get("pos", "0 0 0"), sep=" ") + off
            size = np.fromstring(g.get("size", "0"), sep=" ")
            if g.get("type", "sphere") == "box" and len(size) >= 2:
                ex, ey = float(size[0]), float(size[1])
            else:
                ex = ey = float(size[0]) if len(size) else 0.0
            x0, x1, y0, y1 = min(x0, pos[0] - ex), max(x1, pos[0] + ex), min(y0, pos[1] - ey), max(y1, pos[1] + ey)
    return (0.0, 0.0, 0.0, 0.0) if x0 > x1 else (float(x0), float(x1), float(y0), float(y1))


def appliance_radius(app: ApplianceSpec) -> float:
    """Radius of a circle about the model origin that covers the appliance's footprint (m)."""
    x0, x1, y0, y1 = appliance_footprint(app)
    return max(math.hypot(x, y) for x in (x0, x1) for y in (y0, y1))


def _bodies_with_offsets(parent: ET.Element | None, off: np.ndarray | None = None) -> list[tuple[ET.Element, np.ndarray]]:
    if parent is None:
        return []
    off = np.zeros(3) if off is None else off
    out = []
    for b in parent.findall("body"):
        o = off + np.fromstring(b.get("pos", "0 0 0"), sep=" ")
        out.append((b, o))
        out += _bodies_with_offsets(b, o)
    return out
