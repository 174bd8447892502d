"""World-side disturbances: someone pushes an object while the robot is on its way to it.

:class:`ObjectPush` watches the arm (the world sees it move) and, ``delay`` seconds after the
TCP first moves, slides an object ``distance`` metres along ``heading`` over ``duration``
seconds. The robot is never told: it can only see the object move in its camera frames. Installed
as the :class:`~manualbot.sim.backend.SimBackend`'s ``on_step`` callback.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from manualbot.appliance_model import appliance_footprint
from manualbot.errors import InvalidInput, InvalidParameter
from manualbot.sim.backend import SimBackend
from manualbot.sim.scene import TABLE_CENTRE, TABLE_HALF, World

ARM_MOVING = 0.05  # m/s: the TCP speed at which the arm counts as on its way
CLEARANCE = 0.02  # m the pushed object keeps from every appliance and the table's edge


@dataclass
class ObjectPush:
    """Slide ``obj`` by ``distance`` m along ``heading`` (rad, world) over ``duration`` s,
    starting ``delay`` s after the arm starts moving. ``done`` once it has happened;
    ``start_time`` / ``moved`` record when and how far (world side)."""

    obj: str
    distance: float
    heading: float
    delay: float
    duration: float = 0.3
    start_time: float | None = None
    moved: float = 0.0
    _armed_at: float | None = field(default=None, repr=False)
    _last_tcp: np.ndarray | None = field(default=None, repr=False)
    _last_t: float = field(default=0.0, repr=False)

    def __post_init__(self) -> None:
        if not (0.0 < self.distance <= 0.3 and 0.0 <= self.delay <= 30.0 and 0.0 < self.duration <= 5.0):
            raise InvalidParameter(f"push: need 0 < distance <= 0.3 m, 0 <= delay <= 30 s, 0 < duration <= 5 s; "
                                   f"got {self.distance}, {self.delay}, {self.duration}")

    @property
    def done(self) -> bool:
        return self.start_time is not None and self.moved >= self.distance - 1e-9

    def to_dict(self) -> dict[str, Any]:
        return {"object": self.obj, "distance_m": self.distance, "heading_deg": math.degrees(self.heading),
                "delay_s": self.delay, "start_time_s": self.start_time, "moved_m": self.moved}

    def __call__(self, backend: SimBackend) -> None:
        sim = backend.sim
        t = sim.time
        if self._armed_at is None:
            tcp = sim.site_pose("tcp")[:3, 3]
            if self._last_tcp is not None and t > self._last_t:
                if np.linalg.norm(tcp - self._last_tcp) / (t - self._last_t) > ARM_MOVING:
                    self._armed_at = t
            self._last_tcp, self._last_t = tcp, t
            return
        if self.done or t < self._armed_at + self.delay:
            return
        if self.start_time is None:
            self.start_time = t
        want = self.distance * min(1.0, (t - self.start_time) / self.duration)
        step = want - self.moved
        if step <= 0:
            return
        adr = int(sim.model.joint(f"{self.obj}/free").qposadr[0])
        dof = int(sim.model.joint(f"{self.obj}/free").dofadr[0])
        sim.data.qpos[adr:adr + 2] += step * np.array([math.cos(self.heading), math.sin(self.heading)])
        sim.data.qvel[dof:dof + 6] = 0.0
        self.moved = want


def draw_push(world: World, obj: str, rng: np.random.Generator, distance: tuple[float, float] = (0.03, 0.08),
              delay: tuple[float, float] = (0.3, 1.0)) -> ObjectPush:
    """A push of ``obj`` by a distance and after a delay drawn uniformly in the given ranges
    (m, s), in a random direction that keeps it on the table and clear of the appliances."""
    if obj not in world.task.objects:
        raise InvalidInput(f"cannot push {obj!r}: the task's objects are {sorted(world.task.objects)}")
    if not 0.0 < distance[0] <= distance[1] <= 0.3:
        raise InvalidParameter(f"push distance range must satisfy 0 < low <= high <= 0.3 m, got {distance}")
    x, y, _ = world.placements[obj]
    r = world.task.objects[obj].radius
    d = float(rng.uniform(*distance))
    dl = float(rng.uniform(*delay))
    for _ in range(100):
        h = float(rng.uniform(-math.pi, math.pi))
        p = np.array([x + d * math.cos(h), y + d * math.sin(h)])
        if _clear(world, p, r + CLEARANCE):
            return ObjectPush(obj, d, h, dl)
    raise InvalidInput(f"no direction pushes {obj} by {d:.3f} m and keeps it clear of the appliances")


def _clear(world: World, p: np.ndarray, margin: float) -> bool:
    hx, hy, _ = TABLE_HALF
    if not (TABLE_CENTRE[0] - hx + 0.1 + margin <= p[0] <= TABLE_CENTRE[0] + hx - margin and abs(p[1]) <= hy - margin):
        return False
    for name, app in world.task.appliances.items():
        ax, ay, yaw = world.placements[name]
        c, s = math.cos(yaw), math.sin(yaw)
        lx, ly = c * (p[0] - ax) + s * (p[1] - ay), -s * (p[0] - ax) + c * (p[1] - ay)
        x0, x1, y0, y1 = appliance_footprint(app)
        if x0 - margin < lx < x1 + margin and y0 - margin < ly < y1 + margin:
            return False
    return True


def chain(*callbacks: Callable[[SimBackend], None] | None) -> Callable[[SimBackend], None] | None:
    """One ``on_step`` callback calling each given one in turn (None when there is none)."""
    cbs = [c for c in callbacks if c is not None]
    if not cbs:
        return None

    def call(backend: SimBackend) -> None:
        for c in cbs:
            c(backend)

    return call


__all__ = ["ObjectPush", "draw_push", "chain"]
