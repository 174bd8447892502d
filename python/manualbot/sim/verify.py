"""The verifier: a task folder's success checks evaluated on the simulator's state (world side).

Each check is a declarative predicate of :data:`manualbot.task_folder.CHECK_TYPES`:

- ``horizontal_distance``: an object's axis within ``max_m`` of a part site's vertical line;
- ``upright``: an object tilted at most ``max_deg`` and standing on the table;
- ``presses``: a key or button pressed at least ``min`` times;
- ``state``: an appliance state equals ``equals``;
- ``volume``: a container object or a container part (its ``fill``) holds at least ``min_ml``
  (and at most ``max_ml`` when given: filled to the level, not overfilled);
- ``joint_angle``: a part's joint within [``min_deg``, ``max_deg``];
- ``inside``: an object's centre within ``margin_m`` of a part site's vertical line (and, with
  ``max_z_m``, at most that high above the table: sunk into a slot).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from manualbot.sim.runtime import SimWorld
from manualbot.task_folder import CheckSpec


@dataclass
class Check:
    """One verification check: passed, the measured value, the limit, a readable detail."""

    ok: bool
    value: float | None
    limit: str
    detail: str = ""

    def to_dict(self) -> dict[str, Any]:
        v = None if self.value is None or not math.isfinite(self.value) else float(self.value)
        return {"ok": bool(self.ok), "value": v, "limit": self.limit, "detail": self.detail}


def verify(sim: SimWorld) -> dict[str, Check]:
    """Every check of the simulated task, by name."""
    return {name: _check(sim, c) for name, c in sim.world.task.checks.items()}


def _check(sim: SimWorld, c: CheckSpec) -> Check:
    p, st = c.params, sim.state
    if c.type == "horizontal_distance":
        obj, site = sim.object_pose(p["object"]), sim.part_pose(p["part"])
        d = float(np.linalg.norm(obj[:2, 3] - site[:2, 3]))
        return Check(d <= p["max_m"], d, f"<= {p['max_m']} m", f"{p['object']} {d * 1000:.1f} mm from the {p['part']} axis")
    if c.type == "upright":
        T = sim.object_pose(p["object"])
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, float(T[2, 2])))))
        h = sim.world.task.objects[p["object"]].height
        standing = abs(T[2, 3] - h / 2) < 0.01
        return Check(tilt <= p["max_deg"] and standing, tilt, f"<= {p['max_deg']} deg, standing",
                     f"tilt {tilt:.1f} deg, centre at z = {T[2, 3]:.3f} m")
    if c.type == "presses":
        k = st.keys[p["part"]]
        return Check(k.presses >= p["min"], float(k.presses), f">= {p['min']} presses", f"{k.presses} presses")
    if c.type == "state":
        v = st.states[p["state"]]
        return Check(v == p["equals"], float(v), f"== {p['equals']}", f"{p['state']} is {v}")
    if c.type == "volume":
        what = p.get("object") or p["part"]
        ml = st.liquid_ml[what]
        hi = float(p.get("max_ml", math.inf))
        return Check(p["min_ml"] <= ml <= hi, ml, f"in [{p['min_ml']}, {hi}] ml", f"{ml:.0f} ml in the {what}, {st.spilled_ml:.0f} ml spilled")
    if c.type == "joint_angle":
        deg = math.degrees(sim.joint_position(p["part"]))
        lo, hi = float(p.get("min_deg", -math.inf)), float(p.get("max_deg", math.inf))
        return Check(lo <= deg <= hi, deg, f"in [{lo}, {hi}] deg", f"{p['part']} at {deg:.1f} deg")
    if c.type == "inside":
        obj, site = sim.object_pose(p["object"]), sim.part_pose(p["part"])
        d = float(np.linalg.norm(obj[:2, 3] - site[:2, 3]))
        margin = float(p.get("margin_m", 0.05))
        z = float(obj[2, 3])
        z_max = float(p.get("max_z_m", math.inf))
        return Check(d <= margin and z <= z_max, d, (f"centre <= {z_max} m high, " if "max_z_m" in p else "") + f"<= {margin} m",
                     f"{p['object']} {d * 1000:.1f} mm from the {p['part']} centre, centre {z * 1000:.0f} mm high")
    raise AssertionError(f"unvalidated check type {c.type!r}")  # the loader rejects unknown types


__all__ = ["Check", "verify"]
